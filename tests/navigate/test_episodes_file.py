"""A navigate run writes the worlds it drove as ``episodes.yaml``, and ``--world`` on that file
replays every episode exactly: the same outcomes, times, paths and checks."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from depthnav.config import GenerateConfig, NavigateConfig, load_config
from depthnav.errors import DepthnavError
from depthnav.navigate.models import ModelSetup
from depthnav.navigate.runner import run_navigation
from depthnav.navigate.worlds import episode_world
from depthnav.navigate.worlds.world_file import load_world_file

FAST = ["renderer=raycast", "planner.exhaustive.angles=20", "planner.mppi.samples=100", "timeout=30"]
SAME = ("planner", "knowledge", "outcome", "time_s", "path_length_m", "replannings", "trajectories_checked",
        "shortest_path_m", "spl", "collisions")


def _run(tmp_path, name, world, planners, extra=()):
    cfg = load_config(NavigateConfig, None, [f"world={world}", *FAST, *extra])
    rows, work = run_navigation(cfg, ModelSetup(GenerateConfig(), {}), planners, tmp_path / name, progress=False)
    return cfg, rows, work


@pytest.mark.parametrize("world, planners, extra", [
    ("forest", ["exhaustive", "mppi"], ["scenes=2", "barrels=[3,5]", "knowledge=[costmap]"]),
    ("sector_dense", ["exhaustive"], ["sector.pairs=2", "knowledge=[perception]"]),
])
def test_a_runs_episodes_file_replays_it_exactly(tmp_path, world, planners, extra):
    cfg, rows, work = _run(tmp_path, "first", world, planners, extra)
    episodes = work / "episodes.yaml"
    data = yaml.safe_load(episodes.read_text())
    distinct = len(rows) // (len(planners) * len(cfg.knowledge))
    assert len(data["episodes"]) == distinct
    _, again, _ = _run(tmp_path, "replay", str(episodes), planners, extra)
    assert [[r[k] for k in SAME] for r in again] == [[r[k] for k in SAME] for r in rows]
    # the file's worlds are the run's, solid for solid
    robot = GenerateConfig().robot
    replayed = load_world_file(episodes, robot, cfg.planner.route.resolution)
    first = episode_world(cfg, robot, "sparse" if world == "forest" else "-", rows[0]["barrels"], rows[0]["scene"])
    mine = replayed.episode_world(0)
    assert np.array_equal(mine.solids, first.solids) and np.array_equal(mine.walls, first.walls)
    assert mine.start == first.start and mine.goal == first.goal and mine.direct == first.direct


def test_an_episode_key_drives_its_random_streams(tmp_path):
    """MPPI's sampling is seeded by the key: the same world under another key drives otherwise."""
    cfg, rows, work = _run(tmp_path, "first", "forest", ["mppi"], ["scenes=1", "barrels=[5]", "knowledge=[costmap]"])
    text = (work / "episodes.yaml").read_text()
    assert "key: [5, 0]" in text
    moved = tmp_path / "moved.yaml"
    moved.write_text(text.replace("key: [5, 0]", "key: [5, 1]"))
    _, other, _ = _run(tmp_path, "moved", str(moved), ["mppi"], ["knowledge=[costmap]"])
    _, same, _ = _run(tmp_path, "same", str(work / "episodes.yaml"), ["mppi"], ["knowledge=[costmap]"])
    assert [same[0][k] for k in SAME] == [rows[0][k] for k in SAME]
    assert [other[0][k] for k in SAME] != [rows[0][k] for k in SAME]


@pytest.mark.parametrize("body, message", [
    ("objects: [{kind: can, solids: [[2, 1, 1, 0, 1, 0.2, 0, 0]]}]", "kind 0 (cylinder) or 1 (box)"),
    ("objects: [{kind: can, solids: [[0, 1, 1, 0.5, 0.2, 0.2, 0, 0]]}]", "0 <= z_bottom < z_top"),
    ("objects: [{kind: vase, solids: [[0, 1, 1, 0, 1, 0.2, 0, 0]]}]", "an object given by its solids is"),
    ("objects: [{kind: can, solids: [[0, 1, 1]]}]", "solids[0] must be a list of 8 numbers"),
    ("walls: [{solids: []}]", "solids must be a non-empty list"),
    ("direct: maybe", "direct must be true or false"),
])
def test_bad_exact_solids_are_refused_in_one_line(tmp_path, body, message):
    _refused(tmp_path, f"{body}\nepisodes: [{{start: [0.5, 2, 0], goal: [5.5, 2]}}]\n", message)


@pytest.mark.parametrize("episode, message", [
    ("{start: [0.5, 2, 0], goal: [5.5, 2], key: [1, -2]}", "key must be two non-negative integers"),
    ("{start: [0.5, 2, 0], goal: [5.5, 2], seed: 3}", "optionally with objects and key"),
    ("{start: [0.5, 2, 0], goal: [5.5, 2], objects: [{kind: can, x: 5.5, y: 2}]}", "goal (5.5, 2.0) is inside"),
])
def test_bad_episodes_are_refused_in_one_line(tmp_path, episode, message):
    _refused(tmp_path, f"episodes: [{episode}]\n", message)


def _refused(tmp_path, body: str, message: str) -> None:
    """A 6 x 4 m world file with ``body`` is refused with a message holding ``message``."""
    path = tmp_path / "w.yaml"
    path.write_text("bounds: {x: [0, 6], y: [0, 4]}\n" + body)
    with pytest.raises(DepthnavError) as caught:
        load_world_file(path, GenerateConfig().robot, 0.05)
    assert message in str(caught.value) and "\n" not in str(caught.value)
