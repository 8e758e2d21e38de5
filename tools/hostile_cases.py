"""The case tables of tools/hostile_pass.py, by category (see that file for the outcomes)."""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from hostile_pass import GEN_FAST, NAV_FAST, TINY, Case, Fixtures, refused, run, warned_or_refused

BAD_NUMBERS = ("nan", "abc")
BAD_RANGES = ("[1]", "abc", "[nan, 1]")


def _leaves(tree: dict, prefix: str = "") -> list[tuple[str, object]]:
    out = []
    for key, value in tree.items():
        if isinstance(value, dict):
            out += _leaves(value, f"{prefix}{key}.")
        else:
            out.append((f"{prefix}{key}", value))
    return out


def _defaults(kind: str) -> dict:
    from depthnav.config import GenerateConfig, NavigateConfig, TrainConfig, dump_yaml

    return yaml.safe_load(dump_yaml({"generate": GenerateConfig, "train": TrainConfig,
                                     "navigate": NavigateConfig}[kind]()))


def _bad_values(value: object) -> tuple[str, ...]:
    if isinstance(value, bool):
        return ("3", "[true]")
    if isinstance(value, (int, float)):
        return BAD_NUMBERS
    if isinstance(value, list) and value and all(isinstance(v, (int, float)) for v in value):
        return BAD_RANGES
    return ()


def value_cases(fx: Fixtures) -> list[Case]:
    """--set KEY=VALUE with values no key means (NaN, a word, a list for a number)."""
    cases = []
    for key, value in _leaves(_defaults("generate")):
        for bad in _bad_values(value):
            argv = [*GEN_FAST, "--set", f"{key}={bad}"]
            cases.append(Case("values_generate", f"{key}={bad}", lambda d, a=argv, k=key: refused(
                run(["generate", *a, "--out", str(d / "o.h5")], d), k.split(".")[-1])))
    train_fast = ["--data", str(fx.train), "--val", str(fx.test), "--arch", "compact", "--weights", "none",
                  "--epochs", "1", "--batch-size", "8"]
    skip_train = {"epochs", "batch_size", "weights", "arch", "head", "labels", "device", "lr_schedule", "augment"}
    for key, value in _leaves(_defaults("train")):
        if key in skip_train:
            continue
        for bad in _bad_values(value)[:2]:
            cases.append(Case("values_train", f"{key}={bad}", lambda d, k=key, b=bad: refused(
                run(["train", *train_fast, "--out", str(d / "run"), "--set", f"{k}={b}"], d), k.split(".")[-1])))
    nav_keys = ("scenes", "goal_tolerance", "timeout", "stuck_time", "stuck_distance", "threads",
                "forest.min_spacing", "forest.barrel_radius", "forest.wall_height", "forest.goal",
                "planner.integration_dt", "planner.check_period", "planner.perception_fraction",
                "planner.exhaustive.angles", "planner.dwa.speeds", "planner.learned.k", "planner.learned.sigma",
                "planner.mppi.samples", "planner.costmap.resolution", "planner.costmap.min_height",
                "planner.route.lookahead", "planner.route.resolution", "planner.egocylindrical.width",
                "sector.sectors_x", "sector.door_width", "planner.score.obstacle")
    for key in nav_keys:
        for bad in ("nan", "abc"):
            cases.append(Case("values_navigate", f"{key}={bad}", lambda d, k=key, b=bad: refused(
                run(["navigate", "--scenes", "1", *NAV_FAST, "--out", str(d / "nav"), "--set", f"{k}={b}"], d),
                k.split(".")[-1])))
    return cases


WORLD = """bounds: {x: [0, 8], y: [0, 6]}
wall_thickness: 0.1
wall_height: 1.0
walls:
  - {x0: 4, y0: 0, x1: 4, y1: 2}
objects:
  - {kind: box, x: 2.5, y: 4.5, length: 0.5, width: 0.5, height: 0.8}
  - {kind: cylinder, x: 6, y: 1.5, radius: 0.2, height: 0.6}
episodes:
  - {start: [1, 3, 0], goal: [7, 3]}
"""

WORLD_EDITS: dict[str, tuple[str, str]] = {
    "bounds_inverted": ("x: [0, 8]", "x: [8, 0]"),
    "bounds_one_number": ("x: [0, 8]", "x: [0]"),
    "bounds_nan": ("x: [0, 8]", "x: [0, .nan]"),
    "bounds_scalar": ("bounds: {x: [0, 8], y: [0, 6]}", "bounds: 5"),
    "bounds_missing": ("bounds: {x: [0, 8], y: [0, 6]}\n", ""),
    "bounds_words": ("y: [0, 6]", "y: [zero, six]"),
    "wall_thickness_negative": ("wall_thickness: 0.1", "wall_thickness: -1"),
    "wall_thickness_word": ("wall_thickness: 0.1", "wall_thickness: thick"),
    "wall_height_list": ("wall_height: 1.0", "wall_height: [1, 2]"),
    "wall_height_zero": ("wall_height: 1.0", "wall_height: 0"),
    "wall_height_inf": ("wall_height: 1.0", "wall_height: .inf"),
    "wall_missing_keys": ("{x0: 4, y0: 0, x1: 4, y1: 2}", "{x0: 4, y0: 0}"),
    "wall_word": ("x1: 4, y1: 2", "x1: four, y1: 2"),
    "wall_zero_length": ("{x0: 4, y0: 0, x1: 4, y1: 2}", "{x0: 4, y0: 1, x1: 4, y1: 1}"),
    "walls_scalar": ("walls:\n  - {x0: 4, y0: 0, x1: 4, y1: 2}", "walls: 5"),
    "object_unknown_kind": ("kind: box", "kind: rocket"),
    "object_negative_radius": ("radius: 0.2", "radius: -0.2"),
    "object_zero_length": ("length: 0.5, width", "length: 0, width"),
    "object_nan_x": ("x: 2.5", "x: .nan"),
    "object_missing_x": ("x: 2.5, ", ""),
    "object_yaw_word": ("height: 0.8}", "height: 0.8, yaw: left}"),
    "object_unknown_key": ("height: 0.8}", "height: 0.8, colour: red}"),
    "objects_mapping": ("objects:\n  - {kind: box, x: 2.5, y: 4.5, length: 0.5, width: 0.5, height: 0.8}\n"
                        "  - {kind: cylinder, x: 6, y: 1.5, radius: 0.2, height: 0.6}",
                        "objects: {kind: box}"),
    "object_on_start": ("x: 2.5, y: 4.5", "x: 1.1, y: 3.0"),
    "object_on_goal": ("x: 6, y: 1.5", "x: 7, y: 3"),
    "object_outside": ("x: 2.5, y: 4.5", "x: 25, y: 40"),
    "object_height_word": ("height: 0.6}", "height: tall}"),
    "episodes_empty": ("episodes:\n  - {start: [1, 3, 0], goal: [7, 3]}", "episodes: []"),
    "episodes_missing": ("episodes:\n  - {start: [1, 3, 0], goal: [7, 3]}\n", ""),
    "start_two_numbers": ("start: [1, 3, 0]", "start: [1, 3]"),
    "start_four_numbers": ("start: [1, 3, 0]", "start: [1, 3, 0, 5]"),
    "start_word": ("start: [1, 3, 0]", "start: home"),
    "goal_outside": ("goal: [7, 3]", "goal: [70, 3]"),
    "goal_equals_start": ("goal: [7, 3]", "goal: [1, 3]"),
    "goal_near_start": ("goal: [7, 3]", "goal: [1.1, 3]"),
    "goal_nan": ("goal: [7, 3]", "goal: [.nan, 3]"),
    "start_outside": ("start: [1, 3, 0]", "start: [-5, 3, 0]"),
    "goal_unreachable": ("  - {x0: 4, y0: 0, x1: 4, y1: 2}", "  - {x0: 4, y0: 0, x1: 4, y1: 6}"),
    "episode_key_negative": ("goal: [7, 3]}", "goal: [7, 3], key: [-1, 2]}"),
    "episode_unknown_key": ("goal: [7, 3]}", "goal: [7, 3], speed: 2}"),
    "direct_word": ("wall_height: 1.0", "wall_height: 1.0\ndirect: maybe"),
    "name_list": ("wall_height: 1.0", "wall_height: 1.0\nname: [a, b]"),
    "unknown_top_key": ("wall_height: 1.0", "wall_height: 1.0\nbound: {x: [0, 1]}"),
    "duplicate_key": ("wall_height: 1.0", "wall_height: 1.0\nwall_height: 2.0"),
}
WORLD_TEXTS = {"empty": "", "list": "- 1\n- 2\n", "syntax": "bounds: {x: [0, 8\n", "binary": "\x00\x01\x02garbage\xff"}


def world_cases(fx: Fixtures) -> list[Case]:
    """navigate --world FILE with a broken world file: refused naming the file."""
    cases = []
    texts = {name: WORLD.replace(old, new, 1) for name, (old, new) in WORLD_EDITS.items()} | WORLD_TEXTS
    for name, text in texts.items():
        def go(d: Path, text: str = text) -> str:
            world = d / "world.yaml"
            world.write_bytes(text.encode("utf-8", "surrogateescape"))
            r = run(["navigate", "--world", str(world), "--planners", "exhaustive", "--renderer", "raycast",
                     "--set", "planner.exhaustive.angles=20", "--out", str(d / "nav")], d)
            return refused(r, "world.yaml")
        cases.append(Case("world_files", name, go))
    return cases


NOISE_TEXTS = {
    "rate_above_one": "preset: kinect\nhole_rate: 2\n", "rate_negative": "hole_rate: -0.1\n",
    "rate_word": "hole_rate: often\n", "rate_nan": "hole_rate: .nan\n", "rate_list": "hole_rate: [0.1]\n",
    "preset_unknown": "preset: realsense\n", "preset_list": "preset: [kinect]\n", "preset_number": "preset: 5\n",
    "unknown_key": "preset: kinect\nhole_rat: 0.01\n", "incidence_big": "max_incidence: 2\n",
    "shadow_side_up": "shadow_side: up\n", "hole_radius_big": "hole_radius: 100\n",
    "hole_radius_float": "hole_radius: 1.5\n", "native_width_zero": "native_width: 0\n",
    "axial_inf": "axial: .inf\n", "bool_scale": "axial: true\n", "empty": "", "list": "- kinect\n",
    "syntax": "preset: [kinect\n", "duplicate": "axial: 1\naxial: 2\n",
}


def noise_cases(fx: Fixtures) -> list[Case]:
    """A broken noise file through every command that reads one: refused naming the file."""
    cases = []
    commands: dict[str, Callable[[Path, Path], list[str]]] = {
        "generate": lambda d, f: ["generate", *GEN_FAST, "--noise", str(f), "--out", str(d / "o.h5")],
        "navigate": lambda d, f: ["navigate", "--scenes", "1", *NAV_FAST, "--sensor-noise", str(f),
                                  "--out", str(d / "nav")],
        "evaluate": lambda d, f: ["evaluate", "--checkpoint", str(fx.run_dir / "best.pt"), "--data", str(fx.test),
                                  "--noise", str(f)],
        "predict": lambda d, f: ["predict", f"{fx.test}:0", "--model", str(fx.model), "--noise", str(f)],
    }
    for name, text in NOISE_TEXTS.items():
        for command, argv in commands.items():
            if command in ("evaluate", "predict") and name not in ("rate_word", "preset_list", "empty", "unknown_key",
                                                                   "hole_radius_float", "syntax"):
                continue
            def go(d: Path, text: str = text, argv: Callable = argv) -> str:
                f = d / "sensor.yaml"
                f.write_text(text)
                return refused(run(argv(d, f), d), "sensor.yaml")
            cases.append(Case("noise_files", f"{command}/{name}", go))
    return cases


def _truncated(src: Path, dest: Path, fraction: float = 0.5) -> Path:
    data = src.read_bytes()
    dest.write_bytes(data[: int(len(data) * fraction)])
    return dest


def _flipped(src: Path, dest: Path, seed: int) -> Path:
    data = bytearray(src.read_bytes())
    rng = random.Random(seed)
    start = len(data) // 3
    for _ in range(64):
        i = rng.randrange(start, len(data))
        data[i] ^= 0xFF
    dest.write_bytes(bytes(data))
    return dest


def damaged_cases(fx: Fixtures) -> list[Case]:
    """Every file input given damaged, empty, garbage, a directory or missing: refused naming it."""
    def written(d: Path, src: Path, data: bytes) -> Path:
        (d / f"bad{src.suffix}").write_bytes(data)
        return d / f"bad{src.suffix}"

    def directory(d: Path, src: Path) -> Path:
        (d / f"bad{src.suffix}").mkdir()
        return d / f"bad{src.suffix}"

    kinds: dict[str, Callable[[Path, Path], Path]] = {
        "truncated": lambda src, d: _truncated(src, d / f"bad{src.suffix}"),
        "empty": lambda src, d: written(d, src, b""),
        "garbage": lambda src, d: written(d, src, os.urandom(4096)),
        "directory": lambda src, d: directory(d, src),
        "missing": lambda src, d: d / f"bad{src.suffix}",
    }
    inputs: dict[str, tuple[Path, Callable[[Path, Path], list[str]]]] = {
        "train_data": (fx.train, lambda d, b: ["train", "--data", str(b), "--val", str(fx.test), "--arch", "compact",
                                               "--weights", "none", "--epochs", "1", "--out", str(d / "run")]),
        "train_val": (fx.test, lambda d, b: ["train", "--data", str(fx.train), "--val", str(b), "--arch", "compact",
                                             "--weights", "none", "--epochs", "1", "--out", str(d / "run")]),
        "evaluate_checkpoint": (fx.run_dir / "best.pt", lambda d, b: ["evaluate", "--checkpoint", str(b),
                                                                      "--data", str(fx.test)]),
        "evaluate_data": (fx.test, lambda d, b: ["evaluate", "--checkpoint", str(fx.run_dir / "best.pt"),
                                                 "--data", str(b)]),
        "export_checkpoint": (fx.run_dir / "best.pt", lambda d, b: ["export", "--checkpoint", str(b),
                                                                    "--out", str(d / "m.pt")]),
        "predict_model": (fx.model, lambda d, b: ["predict", f"{fx.test}:0", "--model", str(b)]),
        "navigate_model": (fx.model, lambda d, b: ["navigate", "--model", str(b), "--planners", "learned_to_goal",
                                                   "--scenes", "1", "--barrels", "3", "--out", str(d / "nav")]),
        "inspect_file": (fx.train, lambda d, b: ["inspect", str(b)]),
        "generate_config": (TINY, lambda d, b: ["generate", "--config", str(b), "--out", str(d / "o.h5")]),
    }
    cases = []
    for name, (src, argv) in inputs.items():
        for kind, make in kinds.items():
            def go(d: Path, src: Path = src, argv: Callable = argv, make: Callable = make) -> str:
                bad = make(src, d)
                r = run(argv(d, bad), d)
                return refused(r, "bad")
            cases.append(Case("damaged_files", f"{name}/{kind}", go))
        if src.suffix in (".h5", ".pt"):
            for seed in range(2):
                def flip(d: Path, src: Path = src, argv: Callable = argv, seed: int = seed) -> str:
                    r = run(argv(d, _flipped(src, d / f"bad{src.suffix}", seed)), d)
                    if r.rc == 0 and "Traceback" not in r.err:
                        return "silent"  # flipped bytes in data or weights: should be caught by a checksum
                    return refused(r, "bad")
                cases.append(Case("damaged_files", f"{name}/flipped{seed}", flip))
    return cases


def _npy(d: Path, array: np.ndarray, name: str = "frame.npy") -> Path:
    np.save(d / name, array)
    return d / name


def flag_cases(fx: Fixtures) -> list[Case]:
    """Flags that mean nothing in the mode chosen, and values that mean nothing."""
    nav = ["navigate", "--scenes", "1", *NAV_FAST]
    table: list[tuple[str, Callable[[Path], list[str]], tuple[str, ...], bool]] = [
        ("barrels_with_sector", lambda d: ["navigate", "--world", "sector_sparse", "--barrels", "9", "--scenes", "1",
                                           "--planners", "exhaustive", "--out", str(d / "n")], ("--barrels",), False),
        ("k_without_learned", lambda d: [*nav, "--k", "2,3", "--out", str(d / "n")], ("--k",), True),
        ("noise_seed_without_noise", lambda d: ["evaluate", "--checkpoint", str(fx.run_dir / "best.pt"), "--data",
                                                str(fx.test), "--noise-seed", "3"], ("--noise-seed",), True),
        ("noise_seed_negative_eval", lambda d: ["evaluate", "--checkpoint", str(fx.run_dir / "best.pt"), "--data",
                                                str(fx.test), "--noise", "kinect", "--noise-seed", "-1"],
         ("--noise-seed",), False),
        ("noise_seed_negative_predict", lambda d: ["predict", f"{fx.test}:0", "--model", str(fx.model), "--noise",
                                                   "kinect", "--noise-seed", "-1"], ("--noise-seed",), False),
        ("costmap_min_height_above_robot", lambda d: [*nav, "--set", "planner.costmap.min_height=10",
                                                      "--out", str(d / "n")], ("min_height",), False),
        ("every_without_from_run", lambda d: ["generate", *GEN_FAST, "--every", "2", "--out", str(d / "o.h5")],
         ("--every",), False),
        ("jitter_without_from_run", lambda d: ["generate", *GEN_FAST, "--jitter", "0.1,0.1,0.1",
                                               "--out", str(d / "o.h5")], ("--jitter",), False),
        ("image_size_without_camera_info", lambda d: ["generate", *GEN_FAST, "--image-size", "80x60",
                                                      "--out", str(d / "o.h5")], ("--image-size",), False),
        ("shard_size_not_multiple", lambda d: ["generate", *GEN_FAST, "--shard-size", "3", "--out", str(d / "o.h5")],
         ("--shard-size",), False),
        ("workers_zero", lambda d: ["generate", *GEN_FAST, "--workers", "0", "--out", str(d / "o.h5")],
         ("--workers",), False),
        ("nav_threads_zero", lambda d: [*nav, "--threads", "0", "--out", str(d / "n")], ("threads",), False),
        ("episode_beyond_run", lambda d: [*nav, "--episode", "99", "--out", str(d / "n")], ("--episode",), False),
        ("top_k_zero", lambda d: ["predict", f"{fx.test}:0", "--model", str(fx.model), "--top-k", "0"],
         ("--top-k",), False),
        ("sigma_negative", lambda d: ["predict", f"{fx.test}:0", "--model", str(fx.model), "--goal", "2,0",
                                      "--sigma", "-1"], ("--sigma",), False),
        ("goal_word", lambda d: ["predict", f"{fx.test}:0", "--model", str(fx.model), "--goal", "north"],
         ("--goal",), False),
        ("intrinsics_fx_one", lambda d: ["predict", str(_npy(d, np.full((120, 140), 2.0, np.float32))), "--model",
                                         str(fx.model), "--intrinsics", "1,1,69.5,59.5"], ("intrinsics",), False),
        ("intrinsics_cx_outside", lambda d: ["predict", str(_npy(d, np.full((120, 140), 2.0, np.float32))),
                                             "--model", str(fx.model), "--intrinsics", "138,138,500,59.5"],
         ("intrinsics",), False),
        ("data_weights_one_file_two_weights", lambda d: ["train", "--data", str(fx.train), "--val", str(fx.test),
                                                         "--data-weights", "1,2", "--arch", "compact", "--weights",
                                                         "none", "--epochs", "1", "--out", str(d / "r")],
         ("--data-weights",), False),
        ("frame_negative", lambda d: ["predict", str(_npy(d, np.full((120, 140), -3.0, np.float32))),
                                      "--model", str(fx.model)], ("frame",), True),
        ("frame_strings", lambda d: ["predict", str(_npy(d, np.array([["a"] * 140] * 120))),
                                     "--model", str(fx.model)], ("frame",), False),
        ("frame_3d", lambda d: ["predict", str(_npy(d, np.ones((3, 120, 140), np.float32))),
                                "--model", str(fx.model)], ("frame",), False),
    ]
    cases = []
    for name, argv, names, may_warn in table:
        judge = warned_or_refused if may_warn else refused
        cases.append(Case("flags", name, lambda d, a=argv, n=names, j=judge: j(run(a(d), d), *n)))
    return cases


def all_cases(fx: Fixtures, rng: random.Random) -> list[Case]:
    """Every case of the pass, cheapest categories first."""
    from hostile_runs import (References, concurrency_cases, edit_cases, huge_cases, kill_cases, signal_cases,
                              worker_kill_cases)

    refs = References(fx)
    return [*flag_cases(fx), *world_cases(fx), *noise_cases(fx), *damaged_cases(fx), *value_cases(fx),
            *edit_cases(fx, refs, rng), *signal_cases(fx, refs, rng), *kill_cases(fx, refs, rng),
            *worker_kill_cases(fx, refs, rng), *huge_cases(fx),
            *concurrency_cases(fx)]
