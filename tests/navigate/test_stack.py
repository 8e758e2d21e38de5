"""The navigation stack around the local planners, on constructed world files: goal approach in
every world, the seen global map that replans around what the robot saw, the recovery
behaviours, and no repeated checks when nothing changed."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.navigate import stack_table
from depthnav.navigate.knowledge import CostMapKnowledge
from depthnav.navigate.local import make_planner
from depthnav.navigate.local.base import reach_goal
from tests.conftest import cli

EMBODIMENT = GenerateConfig()

pytestmark = pytest.mark.xdist_group("stack")


def _run(tmp_path: Path, body: str, planners: str, *settings: str, knowledge: str = "costmap") -> list[dict]:
    """Drive every episode of the world file ``body`` and return the CSV rows."""
    world = tmp_path / "w.yaml"
    world.write_text(body)
    out = tmp_path / f"run{len(list(tmp_path.iterdir()))}"
    args = ["navigate", "--world", str(world), "--planners", planners, "--knowledge", knowledge, "--out", str(out),
            "--set", "planner.exhaustive.angles=20", "--set", "planner.dwa.speeds=4",
            "--set", "planner.dwa.turn_rates=5", "--set", "planner.mppi.samples=100", "--set", "timeout=40"]
    for setting in settings:
        args += ["--set", setting]
    proc = cli(*args)
    assert proc.returncode == 0, proc.stderr
    with open(out / "episodes.csv") as fh:
        return list(csv.DictReader(fh))


BEHIND = "bounds: {x: [-1, 4], y: [-1.5, 1.5]}\ndirect: true\nepisodes:\n  - {start: [2.5, 0, 0], goal: [0.3, 0]}\n"


def test_a_goal_behind_the_robot_is_faced_in_the_forest_style_world(tmp_path):
    """direct: true (no global path, as the forest): with the goal approach every planner turns in
    place to the goal behind it and drives the 2.2 m straight there; without it (depthnav 0.x)
    the departure fan never reaches it, and DWA's and MPPI's arcs loop round the long way."""
    on = _run(tmp_path, BEHIND, "exhaustive,dwa,mppi")
    assert [r["outcome"] for r in on] == ["SUCCEEDED"] * 3
    assert all(float(r["path_length_m"]) < 2.0 for r in on)  # 2.2 m less the 0.3 m tolerance
    off = _run(tmp_path, BEHIND, "exhaustive,dwa,mppi", "planner.goal_approach=false")
    assert off[0]["outcome"] == "STUCK"
    assert all(float(b["path_length_m"]) > float(a["path_length_m"]) + 0.5 for a, b in zip(on[1:], off[1:]))


def test_a_candidate_that_reaches_the_goal_ends_there_whatever_lies_beyond():
    """A wall 0.3 m beyond the goal blocks every candidate's far end: with the goal approach the
    chosen plan ends inside the tolerance (free up to there, scored as reaching it)."""
    cfg = NavigateConfig().planner
    km = CostMapKnowledge(EMBODIMENT.robot, EMBODIMENT.camera, (-1.0, 4.0, -2.0, 2.0), cfg.costmap)
    km.occupied[:] = False
    wall_x = km.x0 + np.arange(km.nx) * km.res
    km.inflated[(wall_x >= 1.5)[:, None] & np.ones((1, km.ny), bool)] = True
    goal = (1.2, 0.0)
    planner = make_planner("exhaustive", cfg, EMBODIMENT, km, goal, None, 0, None)
    planner.set_target(np.array(goal), np.zeros(2), np.array(goal))
    planner.goal_tolerance = 0.3
    plan = planner.plan(np.zeros((120, 140), np.float32), (0.0, 0.0, 0.0), 0.0, 0.0)
    assert plan is not None
    assert math.hypot(*(plan.poses[-1, :2] - goal)) <= 0.3  # it ends in the tolerance
    inside = np.hypot(*(plan.poses[:-1, :2] - goal).T) <= 0.3
    assert not inside.any()  # ... at the first pose inside it
    first, reached = reach_goal(plan.candidates, km.first_collision(plan.candidates), np.array(goal), 0.3)
    assert reached.any() and (first[reached] < plan.candidates.shape[1]).all()
    assert not reach_goal(plan.candidates, first, np.array(goal), 0.0)[1].any()  # tolerance 0: off


DOORS = """bounds: {x: [0, 8], y: [0, 6]}
walls:
  - {x0: 4, y0: 0, x1: 4, y1: 2.4}
  - {x0: 4, y0: 3.6, x1: 4, y1: 4.6}
  - {x0: 4, y0: 5.8, x1: 4, y1: 6}
objects:
  - {kind: box, x: 4.75, y: 3.0, length: 0.6, width: 1.8, height: 0.8}
episodes:
  - {start: [1.5, 3, 0], goal: [7, 3]}
"""


def test_the_seen_map_replans_through_the_other_door(tmp_path):
    """A box blocks the door the floor plan's path takes: on the walls-only map the robot ends
    STUCK; with global_map seen the box enters the map, the global path is planned again through
    the second door and the robot gets there."""
    walls = _run(tmp_path, DOORS, "exhaustive", knowledge="perception")
    assert walls[0]["outcome"] == "STUCK" and walls[0]["global_replans"] == "0"
    seen = _run(tmp_path, DOORS, "exhaustive,dwa", "planner.global_map=seen", knowledge="perception,costmap")
    assert [r["outcome"] for r in seen] == ["SUCCEEDED"] * 4
    assert all(int(r["global_replans"]) >= 1 for r in seen)
    assert all(float(r["global_replan_ms_p99"]) > 0 for r in seen)


WALL_AHEAD = "bounds: {x: [0, 4], y: [-1, 1]}\nepisodes:\n  - {start: [0.45, 0, 3.1416], goal: [3, 0]}\n"


def test_recoveries_run_in_turn_and_are_counted(tmp_path):
    """Facing a wall 0.25 m away with the rotation shim off, no candidate survives: without
    recovery the robot ends STUCK (and its replannings re-run no check: the 20 angles are checked
    once); nav2's round robin clears the map, then spins, and it gets there; visual scans once."""
    shim_off = "planner.route.rotate_threshold=0"
    none = _run(tmp_path, WALL_AHEAD, "exhaustive", shim_off)[0]
    assert none["outcome"] == "STUCK" and int(none["replannings"]) > 10
    assert none["trajectories_checked"] == "20"  # one real check; the rest were from the same state
    assert all(none[f"recoveries_{b}"] == "0" for b in ("clear", "spin", "wait", "backup", "scan"))
    nav2 = _run(tmp_path, WALL_AHEAD, "exhaustive", shim_off, "planner.recovery=nav2")[0]
    assert nav2["outcome"] == "SUCCEEDED"
    assert nav2["recoveries_clear"] == "1" and int(nav2["recoveries_spin"]) >= 1 and nav2["recoveries_scan"] == "0"
    assert float(nav2["recovery_spin_s"]) == pytest.approx(1.57 / EMBODIMENT.robot.max_turn_rate, abs=0.02)
    visual = _run(tmp_path, WALL_AHEAD, "exhaustive", shim_off, "planner.recovery=visual")[0]
    assert visual["outcome"] == "SUCCEEDED" and visual["recoveries_scan"] == "1"
    assert float(visual["recovery_scan_s"]) > 1.0  # a full circle of looks and the turn back


def test_recoveries_give_up_after_their_retries(tmp_path):
    """No candidate can ever survive (3 m free asked for in a 2 m room, a spin of a full turn
    comes back to the same view): the episode ends STUCK after exactly ``retries`` behaviours,
    in nav2's order."""
    room = "bounds: {x: [0, 2], y: [-1, 1]}\nepisodes:\n  - {start: [0.45, 0, 3.1416], goal: [1.6, 0]}\n"
    row = _run(tmp_path, room, "exhaustive", "planner.recovery=nav2", "planner.nav2.retries=3",
               "planner.nav2.spin_dist=6.2832", "planner.score.min_free_distance=3",
               "planner.route.rotate_threshold=0")[0]
    assert row["outcome"] == "STUCK"
    assert [row[f"recoveries_{b}"] for b in ("clear", "spin", "wait", "backup")] == ["1", "1", "1", "0"]
    assert float(row["recovery_wait_s"]) == pytest.approx(5.0)


def test_the_stack_table_reads_the_runs(tmp_path):
    """``make stack``'s table: one row per world, stack and knowledge mode, each planner's cell
    its success with the Wilson interval, time to goal and SPL, from the run's own summary."""
    _run(tmp_path, BEHIND, "exhaustive,dwa", knowledge="perception,costmap")
    run = next(p for p in tmp_path.iterdir() if p.name.startswith("run"))
    root = tmp_path / "stack"
    (root / "behind" / "visual").mkdir(parents=True)
    (root / "behind" / "visual" / "summary.json").write_text((run / "summary.json").read_text())
    lines = stack_table.rows(root)
    assert len(lines) == 2 + 2  # header, rule, perception, costmap
    assert lines[2].startswith("| behind | visual | perception | 100 [")
    cells = lines[3].strip("|").split("|")
    assert cells[3].strip().startswith("100 [") and cells[4].strip().startswith("100 [") and cells[5].strip() == ""
    assert stack_table.main([str(tmp_path / "missing")]) == 2
