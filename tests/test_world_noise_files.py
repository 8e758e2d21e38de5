"""A hostile table of world files and noise files: every bad one is refused in one line that
names the file, the key at fault and that key's line (the line marked ``#<`` in each case)."""

from pathlib import Path

import pytest

from conftest import assert_one_line_error, cli
from depthnav.config import RobotConfig
from depthnav.config.noise import resolve_noise
from depthnav.errors import ConfigError, DepthnavError
from depthnav.navigate.worlds.world_file import load_world_file

ROBOT = RobotConfig()
B = "bounds: {x: [0, 6], y: [0, 6]}\n"
EP = "episodes:\n  - {start: [1, 1, 0], goal: [5, 5]}\n"
ONE = "episodes:\n  - start: [1, 1, 0]\n"
"""The start of an episode written as a block, its other keys to follow."""


def _obj(body: str) -> str:
    """A world with one object written as a block mapping whose keys are ``body``'s lines."""
    return B + "objects:\n  - " + body.replace("\n", "\n    ").rstrip(" ") + EP


WORLDS = [  # (id, text, what the message must name)
    ("name-list", "name: [a, b]  #<\n" + B + EP, ["name"]),
    ("name-mapping", "name: {first: a}  #<\n" + B + EP, ["name"]),
    ("bounds-missing", "name: a  #<\n" + EP, ["bounds"]),
    ("bounds-list", "bounds: [0, 6]  #<\n" + EP, ["bounds"]),
    ("bounds-without-y", "bounds: {x: [0, 6]}  #<\n" + EP, ["bounds", "y"]),
    ("bounds-unknown-z", "bounds:\n  x: [0, 6]\n  y: [0, 6]\n  z: [0, 2]  #<\n" + EP, ["bounds", "'z'"]),
    ("bounds-x-one-number", "bounds:\n  x: [6]  #<\n  y: [0, 6]\n" + EP, ["bounds.x"]),
    ("bounds-x-scalar", "bounds:\n  x: 6  #<\n  y: [0, 6]\n" + EP, ["bounds.x"]),
    ("bounds-x-string", "bounds:\n  x: [0, six]  #<\n  y: [0, 6]\n" + EP, ["bounds.x"]),
    ("bounds-y-nan", "bounds:\n  x: [0, 6]\n  y: [0, .nan]  #<\n" + EP, ["bounds.y"]),
    ("bounds-x-inf", "bounds:\n  x: [-.inf, 6]  #<\n  y: [0, 6]\n" + EP, ["bounds.x"]),
    ("bounds-x-reversed", "bounds:\n  x: [6, 0]  #<\n  y: [0, 6]\n" + EP, ["bounds.x"]),
    ("bounds-y-bool", "bounds:\n  x: [0, 6]\n  y: [false, 6]  #<\n" + EP, ["bounds.y"]),
    ("bounds-x-too-wide", "bounds:\n  x: [0, 500]  #<\n  y: [0, 6]\n" + EP, ["bounds.x"]),
    ("wall-thickness-negative", B + "wall_thickness: -0.1  #<\n" + EP, ["wall_thickness"]),
    ("wall-thickness-bool", B + "wall_thickness: true  #<\n" + EP, ["wall_thickness"]),
    ("wall-thickness-huge", B + "wall_thickness: 50  #<\n" + EP, ["wall_thickness"]),
    ("wall-height-string", B + "wall_height: tall  #<\n" + EP, ["wall_height"]),
    ("wall-height-nan", B + "wall_height: .nan  #<\n" + EP, ["wall_height"]),
    ("direct-string", B + "direct: maybe  #<\n" + EP, ["direct"]),
    ("direct-number", B + "direct: 1  #<\n" + EP, ["direct"]),
    ("unknown-top-key", B + "object:  #<\n  - {kind: can, x: 3, y: 3}\n" + EP, ["'object'", "did you mean 'objects'"]),
    ("walls-mapping", B + "walls: {x0: 3, y0: 0, x1: 3, y1: 2}  #<\n" + EP, ["walls"]),
    ("wall-a-number", B + "walls:\n  - 5  #<\n" + EP, ["walls[0]"]),
    ("wall-without-y1", B + "walls:\n  - {x0: 3, y0: 0, x1: 3}  #<\n" + EP, ["walls[0]", "y1"]),
    ("wall-unknown-key", B + "walls:\n  - x0: 3\n    y0: 0\n    x1: 3\n    y1: 2\n    lenght: 2  #<\n" + EP,
     ["walls[0]", "'lenght'"]),
    ("wall-end-nan", B + "walls:\n  - x0: 3\n    y0: 0\n    x1: 3\n    y1: .nan  #<\n" + EP, ["walls[0].y1"]),
    ("wall-of-no-length", B + "walls:\n  - {x0: 3, y0: 2, x1: 3, y1: 2}  #<\n" + EP, ["walls[0]"]),
    ("wall-outside-bounds", B + "walls:\n  - x0: 3\n    y0: 0\n    x1: 3\n    y1: 30  #<\n" + EP, ["walls[0]"]),
    ("wall-thickness-of-one-negative", B + "walls:\n  - {x0: 3, y0: 0, x1: 3, y1: 2, thickness: -1}  #<\n" + EP,
     ["walls[0].thickness"]),
    ("wall-solids-short-row", B + "walls:\n  - solids:\n      - [1, 3, 1, 0, 1, 0.05, 1]  #<\n" + EP,
     ["walls[0].solids[0]"]),
    ("wall-kind-box", B + "walls:\n  - {kind: box, x0: 3, y0: 0, x1: 3, y1: 2}  #<\n" + EP, ["walls[0].kind"]),
    ("wall-solids-and-an-end", B + "walls:\n  - solids: [[1, 3, 1, 0, 1, 0.5, 0.05, 0]]\n    x0: 3  #<\n" + EP,
     ["walls[0]", "x0"]),
    ("objects-scalar", B + "objects: 3  #<\n" + EP, ["objects"]),
    ("object-a-string", B + "objects:\n  - box  #<\n" + EP, ["objects[0]"]),
    ("object-without-kind", B + "objects:\n  - {x: 2, y: 2}  #<\n" + EP, ["objects[0]", "kind"]),
    ("object-kind-typo", _obj("kind: bx  #<\nx: 2\ny: 2\nlength: 0.5\nwidth: 0.5\nheight: 1\n"),
     ["objects[0].kind", "did you mean 'box'"]),
    ("object-kind-list", B + "objects:\n  - {kind: [box], x: 2, y: 2}  #<\n" + EP, ["objects[0].kind"]),
    ("object-radius-negative", _obj("kind: cylinder\nx: 2\ny: 2\nradius: -1  #<\nheight: 0.5\n"),
     ["objects[0].radius"]),
    ("object-radius-string", _obj("kind: cylinder\nx: 2\ny: 2\nradius: '0.2'  #<\nheight: 0.5\n"),
     ["objects[0].radius"]),
    ("object-height-inf", _obj("kind: cylinder\nx: 2\ny: 2\nradius: 0.2\nheight: .inf  #<\n"),
     ["objects[0].height"]),
    ("object-x-null", _obj("kind: can\nx:  #<\ny: 2\n"), ["objects[0].x"]),
    ("object-yaw-in-degrees", _obj("kind: box\nx: 3\ny: 3\nlength: 0.5\nwidth: 0.5\nheight: 1\nyaw: 90  #<\n"),
     ["objects[0].yaw", "radians"]),
    ("object-z-bottom-negative",
     _obj("kind: box\nx: 3\ny: 3\nlength: 0.5\nwidth: 0.5\nheight: 1\nz_bottom: -0.5  #<\n"), ["objects[0].z_bottom"]),
    ("object-unknown-key", _obj("kind: can\nx: 3\ny: 3\ncolour: red  #<\n"), ["objects[0]", "'colour'"]),
    ("object-misspelt-key", _obj("kind: box\nx: 3\ny: 3\nlenght: 0.5  #<\nwidth: 0.5\nheight: 1\n"),
     ["objects[0]", "'lenght'", "did you mean 'length'"]),
    ("object-without-radius", B + "objects:\n  - {kind: cylinder, x: 2, y: 2, height: 0.5}  #<\n" + EP,
     ["objects[0]", "radius"]),
    ("table-top-too-thick",
     B + "objects:\n  - {kind: table, x: 3, y: 3, length: 1, width: 1, height: 0.4, top: 0.5}  #<\n" + EP,
     ["objects[0]", "top"]),
    ("object-width-a-list",
     B + "objects:\n  - {kind: can, x: 1, y: 5}\n  - kind: box\n    x: 3\n    y: 3\n    length: 0.5\n"
         "    width: [0.5]  #<\n    height: 1\n" + EP, ["objects[1].width"]),
    ("object-outside-bounds", B + "objects:\n  - {kind: can, x: 20, y: 2}  #<\n" + EP, ["objects[0]", "outside"]),
    ("objects-overlapping", B + "objects:\n  - {kind: can, x: 3, y: 3}\n  - {kind: can, x: 3.2, y: 3}  #<\n" + EP,
     ["objects 0 (can) and 1 (can) overlap"]),
    ("object-on-a-wall", B + "walls:\n  - {x0: 3, y0: 0, x1: 3, y1: 2}\nobjects:\n  - {kind: can, x: 3, y: 1}  #<\n"
     + EP, ["objects[0]", "wall"]),
    ("solids-kind-2", B + "objects:\n  - {kind: can, solids: [[2, 3, 3, 0, 1, 0.2, 0, 0]]}  #<\n" + EP,
     ["objects[0].solids[0]", "kind"]),
    ("solids-upside-down", B + "objects:\n  - kind: can\n    solids:\n      - [0, 3, 3, 0, 1, 0.2, 0, 0]\n"
                               "      - [0, 3, 3, 0.5, 0.2, 0.2, 0, 0]  #<\n" + EP, ["objects[0].solids[1]"]),
    ("solids-empty", B + "objects:\n  - {kind: can, solids: []}  #<\n" + EP, ["objects[0].solids"]),
    ("solids-and-a-position", B + "objects:\n  - kind: can\n    solids: [[0, 3, 3, 0, 1, 0.2, 0, 0]]\n    x: 3  #<\n"
     + EP, ["objects[0]", "x"]),
    ("solids-kind-unknown", B + "objects:\n  - kind: vase  #<\n    solids: [[0, 3, 3, 0, 1, 0.2, 0, 0]]\n" + EP,
     ["objects[0]", "vase"]),
    ("object-on-the-start", B + "objects:\n  - {kind: can, x: 1.2, y: 1}\n" + ONE.replace("0]\n", "0]  #<\n")
     + "    goal: [5, 5]\n", ["episodes[0].start"]),
    ("object-on-the-goal", B + "objects:\n  - {kind: can, x: 5, y: 5}\n" + ONE + "    goal: [5, 5]  #<\n",
     ["episodes[0].goal"]),
    ("episodes-missing", B.replace("\n", "  #<\n"), ["episodes"]),
    ("episodes-empty", B + "episodes: []  #<\n", ["episodes"]),
    ("episodes-mapping", B + "episodes: {start: [1, 1, 0], goal: [5, 5]}  #<\n", ["episodes"]),
    ("episode-a-list", B + "episodes:\n  - [1, 1, 0]  #<\n", ["episodes[0]"]),
    ("episode-without-goal", B + "episodes:\n  - {start: [1, 1, 0]}  #<\n", ["episodes[0]", "goal"]),
    ("start-two-numbers", B + "episodes:\n  - start: [1, 1]  #<\n    goal: [5, 5]\n", ["episodes[0].start"]),
    ("start-heading-a-word", B + "episodes:\n  - start: [1, 1, north]  #<\n    goal: [5, 5]\n",
     ["episodes[0].start"]),
    ("start-heading-nan", B + "episodes:\n  - start: [1, 1, .nan]  #<\n    goal: [5, 5]\n", ["episodes[0].start"]),
    ("start-heading-in-degrees", B + "episodes:\n  - start: [1, 1, 90]  #<\n    goal: [5, 5]\n",
     ["episodes[0].start", "radians"]),
    ("goal-three-numbers", B + ONE + "    goal: [5, 5, 0]  #<\n", ["episodes[0].goal"]),
    ("goal-a-string", B + ONE + "    goal: '5, 5'  #<\n", ["episodes[0].goal"]),
    ("start-outside-bounds", B + "episodes:\n  - start: [-1, 1, 0]  #<\n    goal: [5, 5]\n",
     ["episodes[0].start", "outside"]),
    ("goal-outside-bounds", B + ONE + "    goal: [5, 9]  #<\n", ["episodes[0].goal", "outside"]),
    ("goal-equal-to-start", B + ONE + "    goal: [1, 1]  #<\n", ["episode 0", "goal", "0 m from the start"]),
    ("goal-within-tolerance", B + ONE + "    goal: [1.2, 1.1]  #<\n", ["episode 0", "goal", "goal tolerance"]),
    ("goal-unreachable", B + "walls:\n  - {x0: 3, y0: 0, x1: 3, y1: 6}\n" + ONE + "    goal: [5, 5]  #<\n",
     ["episode 0", "goal", "cannot be reached"]),
    ("key-a-fraction", B + ONE + "    goal: [5, 5]\n    key: [1.5, 2]  #<\n", ["episodes[0].key"]),
    ("key-negative", B + ONE + "    goal: [5, 5]\n    key: [-1, 0]  #<\n", ["episodes[0].key"]),
    ("key-bool", B + ONE + "    goal: [5, 5]\n    key: [true, 0]  #<\n", ["episodes[0].key"]),
    ("key-one-number", B + ONE + "    goal: [5, 5]\n    key: [1]  #<\n", ["episodes[0].key"]),
    ("episode-misspelt-key", B + ONE + "    goal: [5, 5]\n    gaol: [5, 5]  #<\n",
     ["episodes[0]", "'gaol'", "did you mean 'goal'"]),
    ("episode-objects-scalar", B + ONE + "    goal: [5, 5]\n    objects: 5  #<\n", ["episodes[0].objects"]),
    ("episode-object-x-a-word", B + ONE + "    goal: [5, 5]\n    objects:\n      - {kind: can, x: a, y: 3}  #<\n",
     ["episodes[0].objects[0].x"]),
    ("episode-object-on-its-goal", B + ONE + "    goal: [5, 5]  #<\n    objects: [{kind: can, x: 5, y: 5}]\n",
     ["episodes[0].goal"]),
    ("second-episode-goal-nan",
     B + "episodes:\n  - {start: [1, 1, 0], goal: [5, 5]}\n  - {start: [1, 5, 0], goal: [5, .nan]}  #<\n",
     ["episodes[1].goal"]),
]

NOISES = [  # (id, text, what the message must name)
    ("negative", "axial: -1  #<\n", ["axial"]),
    ("a-word", "axial: lots  #<\n", ["axial"]),
    ("nan", "axial: .nan  #<\n", ["axial"]),
    ("bool", "axial: true  #<\n", ["axial"]),
    ("a-list", "axial: [1]  #<\n", ["axial"]),
    ("a-mapping", "disparity_step: {a: 1}  #<\n", ["disparity_step"]),
    ("inf", "edge_jump: .inf  #<\n", ["edge_jump"]),
    ("negative-metres", "baseline: -0.075  #<\n", ["baseline"]),
    ("probability-over-1", "hole_rate: 2  #<\n", ["hole_rate"]),
    ("probability-negative", "flying_rate: -0.1  #<\n", ["flying_rate"]),
    ("incidence-in-degrees", "max_incidence: 83  #<\n", ["max_incidence", "radians"]),
    ("incidence-zero", "max_incidence: 0  #<\n", ["max_incidence"]),
    ("radius-a-fraction", "hole_radius: 1.5  #<\n", ["hole_radius"]),
    ("radius-too-big", "hole_radius: 11  #<\n", ["hole_radius"]),
    ("radius-negative", "hole_radius: -1  #<\n", ["hole_radius"]),
    ("width-zero", "native_width: 0  #<\n", ["native_width"]),
    ("width-a-fraction", "native_width: 640.5  #<\n", ["native_width"]),
    ("side-unknown", "shadow_side: up  #<\n", ["shadow_side"]),
    ("side-a-list", "shadow_side: [left]  #<\n", ["shadow_side"]),
    ("unknown-key", "blur: 1  #<\n", ["blur"]),
    ("misspelt-key", "axail: 1  #<\n", ["axail", "did you mean 'axial'"]),
    ("preset-unknown", "preset: kinect_v9  #<\n", ["preset"]),
    ("preset-a-list", "preset: [kinect]  #<\n", ["preset"]),
    ("preset-null", "preset:  #<\n", ["preset"]),
    ("third-line", "preset: kinect\naxial: 1\nlateral: -2  #<\n", ["lateral"]),
    ("after-comments", "# mine\n\npreset: kinect\nhole_rate: 1.5  #<\n", ["hole_rate"]),
    ("string-number", "axial_base: 1e-3x  #<\n", ["axial_base"]),
    ("on-a-preset", "preset: kinect_heavy\nshadow: -1  #<\n", ["shadow"]),
]


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return path


def _marked_line(text: str) -> int:
    """The 1-based line of the case's ``#<`` mark."""
    (line,) = [i + 1 for i, row in enumerate(text.splitlines()) if row.endswith("#<")]
    return line


def _assert_names(message: str, path: Path, text: str, names: list[str]) -> None:
    """One line that starts with FILE:LINE: and names everything in ``names``."""
    assert "\n" not in message, message
    assert message.startswith(f"{path}:{_marked_line(text)}: "), message
    for name in names:
        assert name in message, (name, message)


@pytest.mark.parametrize("text, names", [c[1:] for c in WORLDS], ids=[c[0] for c in WORLDS])
def test_a_bad_world_file_names_the_file_the_key_and_its_line(tmp_path, text, names):
    path = _write(tmp_path, text)
    with pytest.raises(DepthnavError) as info:
        load_world_file(path, ROBOT, 0.05, goal_tolerance=0.3)
    _assert_names(str(info.value), path, text, names)


@pytest.mark.parametrize("text, names", [c[1:] for c in NOISES], ids=[c[0] for c in NOISES])
def test_a_bad_noise_file_names_the_file_the_key_and_its_line(tmp_path, text, names):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        resolve_noise(str(path))
    _assert_names(str(info.value), path, text, names)


def test_the_table_is_hostile_enough():
    assert len(WORLDS) + len(NOISES) >= 40


def _case(table: list, name: str) -> tuple[str, list[str]]:
    return next((text, names) for n, text, names in table if n == name)


@pytest.mark.parametrize("name", ["object-radius-negative", "start-heading-in-degrees", "object-misspelt-key",
                                  "second-episode-goal-nan"])
def test_navigate_refuses_a_bad_world_file_in_one_line(tmp_path, name):
    text, names = _case(WORLDS, name)
    path = _write(tmp_path, text)
    out = tmp_path / "run"
    proc = cli("navigate", "--world", str(path), "--planners", "exhaustive", "--renderer", "raycast",
               "--out", str(out))
    assert_one_line_error(proc, f"error: {path}:{_marked_line(text)}: ")
    assert all(n in proc.stderr for n in names) and not out.exists()


@pytest.mark.parametrize("name", ["negative", "misspelt-key", "third-line"])
def test_generate_evaluate_and_navigate_refuse_a_bad_noise_file_in_one_line(tmp_path, name):
    text, names = _case(NOISES, name)
    path = _write(tmp_path, text)
    where = f"{path}:{_marked_line(text)}: "
    missing = str(tmp_path / "none.pt")
    for proc in (cli("generate", "--config", "configs/generate_tiny.yaml", "--noise", str(path),
                     "--out", str(tmp_path / "x.h5")),
                 cli("evaluate", "--checkpoint", missing, "--data", missing, "--noise", f"kinect,{path}"),
                 cli("navigate", "--planners", "exhaustive", "--sensor-noise", str(path), "--out", str(tmp_path / "r"))):
        assert_one_line_error(proc, where)
        assert all(n in proc.stderr for n in names)
    assert not (tmp_path / "x.h5").exists() and not (tmp_path / "r").exists()
