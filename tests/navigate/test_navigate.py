import csv

import numpy as np
import pytest

from conftest import assert_one_line_error, cli, forest_episode
from depthnav.config import GenerateConfig, NavigateConfig, load_config
from depthnav.errors import DepthnavError
from depthnav.navigate.episode import StuckDetector
from depthnav.navigate.knowledge import CostMapKnowledge, PerceptionKnowledge
from depthnav.navigate.local import make_planner
from depthnav.navigate import results
from depthnav.navigate.models import ModelSetup
from depthnav.navigate.runner import run_navigation
from depthnav.navigate.worlds.forest import sample_forest, scene_rng
from depthnav.sensor import GLDepthRenderer

CFG = NavigateConfig()
EMBODIMENT = GenerateConfig()


@pytest.fixture(scope="module")
def models(compact_runs):
    """Exported compact models for both heads the planners use (the session's)."""
    return {head: compact_runs.model(head) for head in ("collision_free", "best_angle")}


def test_forests_keep_the_spacing_and_the_spawn_zone():
    for dense in (False, True):
        for scene in range(20):
            rng = scene_rng(0, "dense" if dense else "sparse", 7, scene)
            b = sample_forest(CFG.forest, EMBODIMENT.robot, 7, rng, dense)
            d = np.hypot(b[:, None, 0] - b[None, :, 0], b[:, None, 1] - b[None, :, 1])
            assert d[~np.eye(7, dtype=bool)].min() >= 1.0
            xr = CFG.forest.dense_spawn_x if dense else CFG.forest.spawn_x
            assert b[:, 0].min() >= xr[0] and b[:, 0].max() <= xr[1]
    a = sample_forest(CFG.forest, EMBODIMENT.robot, 5, scene_rng(3, "sparse", 5, 1))
    assert np.array_equal(a, sample_forest(CFG.forest, EMBODIMENT.robot, 5, scene_rng(3, "sparse", 5, 1)))
    with pytest.raises(DepthnavError, match="cannot place"):
        sample_forest(CFG.forest, EMBODIMENT.robot, 60, scene_rng(0, "dense", 60, 0), True)


def test_costmap_remembers_what_it_saw():
    renderer = GLDepthRenderer(EMBODIMENT.robot, EMBODIMENT.camera, 1)
    barrel = np.array([[3.0, 0.0, 0.229, 0.737]])
    costmap = CostMapKnowledge(EMBODIMENT.robot, EMBODIMENT.camera, CFG.forest.bounds, CFG.planner.costmap)
    costmap.observe(renderer.render(barrel, (0.0, 0.0, 0.0)), (0.0, 0.0, 0.0))
    near = np.array([[[2.6, 0.0, 0.0], [3.0, 1.5, 0.0], [1.0, 0.0, 0.0]]])
    assert costmap.collides(near).tolist() == [[True, False, False]]
    # Turned away, the robot no longer sees the barrel: the cost map still knows it, PiPS does not.
    away = (0.0, 0.0, np.pi / 2)
    depth = renderer.render(barrel, away)
    costmap.observe(depth, away)
    pips = PerceptionKnowledge(EMBODIMENT.robot, EMBODIMENT.camera, EMBODIMENT.labels)
    pips.observe(depth, away)
    assert costmap.collides(near)[0, 0] and not pips.collides(near)[0, 0]


def test_costmap_marks_only_points_in_its_height_band_and_range():
    """A floor return lifted 4 cm by sensor noise is an obstacle under the default band (from the
    robot's 3 cm floor tolerance) and ignored from costmap.min_height 5 cm; a return beyond
    costmap.obstacle_range is never marked."""
    import dataclasses

    from depthnav.camera import pixel_rays

    rays = pixel_rays(EMBODIMENT.camera)
    depth = np.full((EMBODIMENT.camera.height, EMBODIMENT.camera.width), np.nan)
    v, u = EMBODIMENT.camera.height - 20, EMBODIMENT.camera.width // 2  # a pixel looking down at the floor
    s = (EMBODIMENT.camera.mount_z - 0.04) / -rays[v, u, 2]  # its ray reaches 4 cm above the floor here
    depth[v, u] = s
    depth[60, 70] = 4.0  # straight ahead, at the robot's height band, 4 m away
    point = EMBODIMENT.camera.mount_x + s * rays[v, u, 0]
    probes = np.array([[[point, 0.0, 0.0], [EMBODIMENT.camera.mount_x + 4.0, 0.0, 0.0]]])
    for planner, marked in ((CFG.planner.costmap, [True, True]),
                            (dataclasses.replace(CFG.planner.costmap, min_height=0.05), [False, True]),
                            (dataclasses.replace(CFG.planner.costmap, obstacle_range=3.0), [True, False])):
        costmap = CostMapKnowledge(EMBODIMENT.robot, EMBODIMENT.camera, CFG.forest.bounds, planner)
        costmap.observe(depth, (0.0, 0.0, 0.0))
        assert costmap.collides(probes)[0].tolist() == marked


def test_stuck_detector():
    d = StuckDetector(5.0, 0.05)
    assert not any(d.add(t * 0.1, np.array([0.001 * t, 0.0, 0.0])) for t in range(50))
    assert d.add(5.0, np.array([0.049, 0.0, 0.0]))
    moving = StuckDetector(5.0, 0.05)
    assert not any(moving.add(t * 0.1, np.array([0.05 * t, 0.0, 0.0])) for t in range(100))


@pytest.mark.parametrize("name, knowledge", [("exhaustive", "perception"), ("exhaustive", "costmap"),
                                             ("dwa", "costmap"), ("dwa", "perception")])
def test_planners_reach_the_goal_through_an_empty_forest(name, knowledge):
    from depthnav.navigate.knowledge import make_knowledge

    k = make_knowledge(knowledge, EMBODIMENT, CFG.forest.bounds, CFG.planner.costmap)
    planner = make_planner(name, CFG.planner, EMBODIMENT, k, CFG.forest.goal)
    result = forest_episode(CFG, EMBODIMENT, planner, np.zeros((0, 4)))
    assert result.outcome == "SUCCEEDED"
    assert 7.6 < result.path_length < 9.0 and result.time < 30
    assert result.trajectories_checked == 200 * result.replannings
    assert result.path is not None and np.hypot(*(result.path[-1, :2] - [8.0, 0.0])) <= 0.3


def test_exhaustive_search_avoids_a_barrel_dead_ahead():
    barrels = np.array([[3.0, 0.0, 0.229, 0.737]])
    for knowledge in (PerceptionKnowledge(EMBODIMENT.robot, EMBODIMENT.camera, EMBODIMENT.labels),
                      CostMapKnowledge(EMBODIMENT.robot, EMBODIMENT.camera, CFG.forest.bounds, CFG.planner.costmap)):
        planner = make_planner("exhaustive", CFG.planner, EMBODIMENT, knowledge, CFG.forest.goal)
        result = forest_episode(CFG, EMBODIMENT, planner, barrels)
        assert result.outcome == "SUCCEEDED", knowledge.kind
        clearance = np.hypot(result.path[:, 0] - 3.0, result.path[:, 1]).min()
        assert clearance > 0.229 + 0.178 + 0.02  # it went round, with the safety margin


def test_results_do_not_depend_on_the_number_of_workers(tmp_path, models):
    cfg = load_config(NavigateConfig, None, ["scenes=2", "barrels=[3]"])
    heads = ModelSetup(EMBODIMENT, {"collision_free": models["collision_free"], "best_angle": models["best_angle"]})
    planners = ["exhaustive", "learned_gaussian", "naive"]
    one, _ = run_navigation(cfg, heads, planners, tmp_path / "one", workers=1, progress=False)
    two, _ = run_navigation(cfg, heads, planners, tmp_path / "two", workers=2, progress=False)
    timing = set(results.TIMING_FIELDS)
    strip = lambda rows: [{k: v for k, v in r.items() if k not in timing} for r in rows]  # noqa: E731
    assert strip(one) == strip(two)
    assert len(one) == 2 * (2 + 2 + 1)  # two knowledge kinds each, naive once
    with open(tmp_path / "one" / "episodes.csv") as fh:
        assert len(list(csv.DictReader(fh))) == len(one)
    assert not (tmp_path / "one" / "episodes.csv.partial").exists()
    learned = [r for r in one if r["planner"] == "learned_gaussian"]
    assert all(r["checked_per_replanning"] <= cfg.planner.learned.k for r in learned)
    assert all(r["trajectories_checked"] == 0 for r in one if r["planner"] == "naive")
    # Inference ran with one intra-op thread in the main process and in both spawned workers.
    assert {r["inference_threads"] for r in one + two} == {1}
    import os

    busy = load_config(NavigateConfig, None, ["scenes=1", "barrels=[3]", f"threads={os.cpu_count()}"])
    with pytest.raises(DepthnavError, match="oversubscribes"):
        run_navigation(busy, heads, planners, tmp_path / "busy", workers=2, progress=False)


def test_navigate_cli_end_to_end(tmp_path, models):
    out = tmp_path / "nav"
    proc = cli("navigate", "--model", str(models["collision_free"]), "--model", str(models["best_angle"]),
               "--planners", "all", "--barrels", "3", "--scenes", "1", "--out", str(out), "--episode", "0",
               "--set", "planner.exhaustive.angles=40", "--set", "planner.dwa.turn_rates=4")
    assert proc.returncode == 0, proc.stderr
    for text in ("exhaustive", "dwa", "learned_to_goal", "learned_gaussian", "naive", "95% CI"):
        assert text in proc.stdout
    for name in ("episodes.csv", "summary.json", "success.png", "pareto.png", "episode_0.png", "config.yaml"):
        assert (out / name).is_file()
    sweep = cli("navigate", "--model", str(models["collision_free"]), "--planners", "learned_gaussian",
                "--barrels", "5", "--scenes", "1", "--k", "2,3", "--out", str(tmp_path / "sweep"))
    assert sweep.returncode == 0, sweep.stderr
    assert "dense" in sweep.stdout and sweep.stdout.count("learned_gaussian") == 4


def test_bad_navigate_input(tmp_path, models):
    cf, best = str(models["collision_free"]), str(models["best_angle"])
    base = ["navigate", "--scenes", "1", "--barrels", "3", "--out"]
    assert_one_line_error(cli(*base, str(tmp_path / "a"), "--model", cf, "--planners", "teb"), "unknown planner 'teb'")
    assert_one_line_error(cli(*base, str(tmp_path / "b"), "--model", cf, "--planners", "naive"), "needs a best_angle model")
    assert_one_line_error(cli(*base, str(tmp_path / "c"), "--model", best, "--planners", "learned_to_goal"),
              "needs a collision_free model")
    assert_one_line_error(cli(*base, str(tmp_path / "d"), "--model", cf, "--set", "camera.fx=100", "--set", "camera.fy=100"),
              "camera.fx, camera.fy comes from the model")
    forced = cli(*base, str(tmp_path / "e"), "--model", cf, "--planners", "learned_to_goal",
                 "--set", "camera.fx=100", "--set", "camera.fy=100", "--force")
    assert forced.returncode == 0 and "warning: overriding the model's camera.fx=100" in forced.stderr
    assert "camera.fx=100 (model: 138.565)" in (tmp_path / "e" / "provenance.json").read_text()
    assert_one_line_error(cli("navigate", "--scenes", "1", "--barrels", "60", "--out", str(tmp_path / "f"),
                      "--planners", "exhaustive"), "cannot place")
    (tmp_path / "g").mkdir()
    assert_one_line_error(cli(*base, str(tmp_path / "g"), "--planners", "exhaustive"), "already exists")
    note = cli(*base, str(tmp_path / "h"), "--model", cf, "--planners", "all",
               "--set", "planner.exhaustive.angles=20", "--set", "planner.dwa.turn_rates=2")
    assert note.returncode == 0 and "note: skipping planner naive" in note.stderr


def test_navigation_benchmark_reports_checks_and_planning_percentiles_quiet_and_loaded():
    from depthnav.navigate.bench import format_report, run_benchmark

    bench = run_benchmark("compact", barrels=3, scenes=1)
    assert set(name for name, _ in bench.rows) == {"exhaustive", "dwa", "mppi", "learned_to_goal", "learned_gaussian",
                                                   "naive"}
    for (name, kind), row in bench.rows.items():
        assert row.parts["generation"] > 0
        assert (row.parts["inference"] > 0) == name.startswith(("learned", "naive"))
        expected = {"naive": 0, "exhaustive": 200, "dwa": 200, "mppi": 1001}.get(name, row.checked)
        assert row.checked == pytest.approx(expected, abs=1.0 if name == "mppi" else 0.0)
        for load in ("quiet", "loaded"):
            assert 0 < row.p50[load] <= row.p99[load]
        # The median replanning costs about what the mean of its parts says (sensing apart), and
        # the fallback's share is a share of generation and checking.
        parts = row.parts["inference"] + row.parts["generation"] + row.parts["checking"]
        assert row.p50["quiet"] < 3 * parts + 1.0
        assert row.parts["sensing"] > 0 and 0 <= row.parts["fallback"] <= row.parts["generation"] + row.parts["checking"]
    report = format_report(bench)
    assert "p99 loaded" in report and "learned to-goal PiPS local planning p50" in report


def test_pareto_points_pool_every_replanning_of_each_planner():
    from depthnav.navigate.report import pareto_points

    def row(planner, outcome, replans, checked, local):
        return {"planner": planner, "knowledge": "perception", "k": 5, "outcome": outcome, "replannings": replans,
                "trajectories_checked": checked, "local_planning_ms_per_replanning": local}

    rows = [row("exhaustive", "SUCCEEDED", 10, 2000, 10.0), row("exhaustive", "STUCK", 30, 6000, 4.0),
            row("learned_to_goal", "SUCCEEDED", 20, 100, 2.0), row("naive", "COLLISION", 5, 0, 1.0)]
    points = {p["planner"]: p for p in pareto_points(rows)}
    ex = points["exhaustive"]
    assert ex["success"] == 0.5 and ex["checked_per_replanning"] == 200.0
    assert ex["local_ms"] == pytest.approx((10 * 10.0 + 30 * 4.0) / 40)  # pooled by replanning
    assert 0 < ex["ci_low"] < 0.5 < ex["ci_high"] < 1
    assert points["learned_to_goal"]["local_ms"] == pytest.approx(2.0) and points["naive"]["success"] == 0.0


def test_every_planner_reaches_the_goal_in_an_empty_sector_world(tmp_path, models):
    """Two sectors, one door, no objects: every checked planner, in both knowledge modes, follows
    the global path through the door (the naive planner checks nothing, so it is left out)."""
    cfg = load_config(NavigateConfig, None, ["world=sector_sparse", "sector.sectors_x=2", "sector.sectors_y=1",
                                             "sector.sparse_objects=0", "sector.pairs=1", "renderer=raycast",
                                             "planner.exhaustive.angles=50", "planner.mppi.samples=300"])
    heads = ModelSetup(EMBODIMENT, {"collision_free": models["collision_free"]})
    planners = ["exhaustive", "dwa", "mppi", "learned_to_goal", "learned_gaussian"]
    rows, _ = run_navigation(cfg, heads, planners, tmp_path / "sector", workers=2, progress=False)
    assert len(rows) == len(planners) * 2
    assert all(r["outcome"] == "SUCCEEDED" for r in rows), [(r["planner"], r["knowledge"], r["outcome"]) for r in rows]
    straight = 4.0  # sector centre to sector centre through the door, at least
    assert all(r["shortest_path_m"] >= straight - 1e-6 and 0.5 < r["spl"] <= 1.0 for r in rows)
