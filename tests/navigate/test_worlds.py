"""The navigation worlds: Sector World layouts, world files, walls, overhangs, SPL and the global
planner's role in an episode; real MuJoCo scenes and real episodes."""

import csv

import mujoco
import numpy as np
import pytest

from conftest import assert_one_line_error, cli
from depthnav import objects
from depthnav.collision import PerceptionChecker, checked_radius
from depthnav.config import GenerateConfig, NavigateConfig, load_config
from depthnav.navigate.grid import OccupancyGrid
from depthnav.navigate.results import spl
from depthnav.navigate.drive_parts import scene_mjcf
from depthnav.navigate.geometry import World
from depthnav.navigate.worlds import episode_world
from depthnav.navigate.worlds.forest import forest_world
from depthnav.navigate.worlds.sector import all_connected, build_layout, sector_pair
from depthnav.sensor import make_renderer
from depthnav.trajectory import trajectory_poses

WORLD = GenerateConfig()
ROBOT = WORLD.robot
BAND = (ROBOT.floor_tolerance, ROBOT.height)


@pytest.mark.parametrize("name", ["sector_sparse", "sector_dense"])
def test_sector_layouts_are_static_spaced_and_connected(name):
    cfg = NavigateConfig().sector
    a = build_layout(name, cfg, ROBOT, 0.05)
    b = build_layout(name, cfg, ROBOT, 0.05)
    assert np.array_equal(a.solids, b.solids)  # seeded: the same world every time
    assert len(a.objects) == cfg.sectors_x * cfg.sectors_y * (cfg.dense_objects if name == "sector_dense"
                                                              else cfg.sparse_objects)
    for i, obj in enumerate(a.objects):
        assert objects.footprint_gap(obj, a.walls) > cfg.object_spacing
        assert objects.footprint_distance(obj, a.centres).min() >= cfg.centre_clearance
        assert objects.footprint_distance(obj, a.doors).min() >= cfg.door_clearance
        for other in a.objects[:i]:
            assert objects.footprint_gap(obj, other) > cfg.object_spacing
    grid = OccupancyGrid.from_solids(a.solids, a.bounds, 0.05, checked_radius(ROBOT), BAND)
    assert all_connected(grid, a.centres)
    expected = set(cfg.dense_kinds if name == "sector_dense" else cfg.sparse_kinds)
    assert set(a.kinds) == expected


def test_the_dense_world_has_more_kinds_and_objects_than_the_sparse_one():
    cfg = NavigateConfig().sector
    sparse, dense = build_layout("sector_sparse", cfg, ROBOT, 0.05), build_layout("sector_dense", cfg, ROBOT, 0.05)
    assert len(set(dense.kinds)) > len(set(sparse.kinds)) and len(dense.objects) > len(sparse.objects)
    assert {"table", "low"} <= set(dense.kinds)


def test_sector_pairs_are_two_different_sectors_and_start_facing_the_route():
    drawn = [sector_pair(9, 0, p) for p in range(35)]
    # Drawn as documented: PCG64 over SeedSequence(seed, spawn_key=(7, pair)), a start of the 9
    # sectors and a goal of the other 8.
    expected = []
    for p in range(35):
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(0, spawn_key=(7, p))))
        start, goal = int(rng.integers(9)), int(rng.integers(8))
        expected.append((start, goal + (goal >= start)))
    assert drawn == expected and all(a != g for a, g in drawn)
    assert len(set(drawn)) == 26  # 35 draws from the 72 ordered pairs of two different sectors
    assert {sector_pair(9, 0, p) for p in range(2000)} == {(a, g) for a in range(9) for g in range(9) if a != g}
    cfg = load_config(NavigateConfig, None, ["world=sector_sparse"])
    scene = episode_world(cfg, ROBOT, "-", 0, 0)
    from depthnav.navigate.routing.route import known_path

    path = known_path(scene, ROBOT, 0.05, cfg.planner.route.clearance)
    d = path[1] - path[0]
    assert scene.start[2] == pytest.approx(np.arctan2(d[1], d[0]))
    assert np.allclose(path[0], scene.start[:2]) and np.allclose(path[-1], scene.goal)


def test_a_table_overhang_is_caught_by_pips_and_by_the_world_check():
    """Legs wide apart, top below the robot's 0.48 m: a straight run between the legs hits the top."""
    low_table = objects.table(2.0, 0.0, 1.0, 1.0, 0.42)
    high_table = objects.table(2.0, 0.0, 1.0, 1.0, 0.60)  # the robot passes under this one
    poses = trajectory_poses(WORLD.trajectory, ROBOT)[WORLD.trajectory.n_angles // 2][None]  # straight ahead
    assert np.abs(poses[0, :, 1]).max() < 1e-9
    under = (np.abs(poses[0, :, 0] - 2.0) < 0.3)
    world_check = objects.SolidChecker(checked_radius(ROBOT), *BAND)
    pips = PerceptionChecker(poses, ROBOT, WORLD.camera, WORLD.labels)
    for table, blocked in ((low_table, True), (high_table, False)):
        scene = World("t", (-1.0, 6.0, -3.0, 3.0), table, np.zeros((0, 8)), (0.0, 0.0, 0.0), (5.0, 0.0))
        renderer = make_renderer("raycast", ROBOT, WORLD.camera, 0, scene_mjcf(scene, WORLD))
        depth = renderer.render(None, (0.0, 0.0, 0.0))
        legs_only = objects.SolidChecker(checked_radius(ROBOT), *BAND).check(poses, table[:4])
        assert not legs_only[0, under].any()  # the legs are clear of the straight run
        assert bool(world_check.check(poses, table)[0, under].all()) == blocked
        assert bool(pips.check(depth)[0, under].any()) == blocked


def test_spl_of_constructed_episodes():
    assert spl(True, 10.0, 12.5) == pytest.approx(0.8)
    assert spl(True, 10.0, 9.0) == 1.0  # never above 1 (a path a little shorter than the grid's)
    assert spl(False, 10.0, 10.0) == 0.0
    assert spl(True, float("nan"), 5.0) == 0.0


def _world_file(tmp_path, body: str):
    path = tmp_path / "w.yaml"
    path.write_text(body)
    return path


def test_walls_are_collisions_and_a_world_file_runs(tmp_path):
    """The naive planner drives straight ahead unchecked: into the wall at x = 3 m."""
    world = _world_file(tmp_path, "bounds: {x: [-1, 3], y: [-1, 1]}\n"
                                  "episodes:\n  - {start: [0, 0, 0], goal: [0, 0.7]}\n"
                                  "  - {start: [0, 0, 1.5708], goal: [0, 0.7]}\n")
    out = tmp_path / "run"
    proc = cli("navigate", "--world", str(world), "--planners", "exhaustive", "--renderer", "raycast",
               "--set", "planner.exhaustive.angles=20", "--set", "planner.route.rotate_threshold=0",
               "--out", str(out), "--save-mjcf", str(tmp_path / "w.xml"))
    assert proc.returncode == 0, proc.stderr
    with open(out / "episodes.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["world"] for r in rows} == {"w"} and len(rows) == 4
    assert all(r["outcome"] == "SUCCEEDED" for r in rows if r["scene"] == "1")  # facing the goal
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "w.xml"))
    assert model.ngeom == 4 + 2  # four walls, the floor and the robot
    straight = forest_world(NavigateConfig().forest, np.zeros((0, 4)))
    assert len(straight.solids) == 4 and len(straight.walls) == 4  # the forest is walled in too


def test_world_checks_the_bumper_against_walls():
    from conftest import forest_episode
    from depthnav.navigate.knowledge import make_knowledge
    from depthnav.navigate.local import make_planner
    from test_analytic import StraightAhead

    cfg = NavigateConfig()
    cfg.forest.world_x = (-1.0, 3.0)  # the wall stands 3 m ahead
    cfg.forest.goal = (2.5, 0.9)  # off the straight line: the naive planner never gets there
    cfg.planner.goal_approach = False  # (with it, the rotation shim would face the goal beside it)
    knowledge = make_knowledge("perception", WORLD, cfg.forest.bounds, cfg.planner.costmap)
    planner = make_planner("naive", cfg.planner, WORLD, knowledge, cfg.forest.goal, StraightAhead())
    result = forest_episode(cfg, WORLD, planner, np.zeros((0, 4)), "raycast")
    assert result.outcome == "COLLISION"
    step = WORLD.trajectory.speed * WORLD.trajectory.pose_dt
    assert 3.0 - ROBOT.radius < result.path[-1, 0] <= 3.0 - ROBOT.radius + step + 1e-9  # at first touch


def test_bad_world_input_is_one_line(tmp_path):
    base = ["navigate", "--planners", "exhaustive", "--renderer", "raycast", "--out"]
    assert_one_line_error(cli(*base, str(tmp_path / "a"), "--world", "moon"), "unknown world 'moon'")
    assert_one_line_error(cli(*base, str(tmp_path / "b"), "--world", str(tmp_path / "none.yaml")),
                          "does not exist")
    overlap = _world_file(tmp_path, "bounds: {x: [0, 6], y: [0, 4]}\nobjects:\n"
                                    "  - {kind: box, x: 2, y: 2, length: 1, width: 1, height: 0.8}\n"
                                    "  - {kind: cylinder, x: 2.6, y: 2, radius: 0.2, height: 0.8}\n"
                                    "episodes:\n  - {start: [0.5, 0.5, 0], goal: [5, 3]}\n")
    assert_one_line_error(cli(*base, str(tmp_path / "c"), "--world", str(overlap)),
                          "objects 0 (box) and 1 (cylinder) overlap")
    closed = _world_file(tmp_path, "bounds: {x: [0, 6], y: [0, 4]}\nwalls:\n  - {x0: 3, y0: 0, x1: 3, y1: 4}\n"
                                   "episodes:\n  - {start: [1, 2, 0], goal: [5, 2]}\n")
    assert_one_line_error(cli(*base, str(tmp_path / "d"), "--world", str(closed)),
                          "episode 0: the goal (5.0, 2.0) cannot be reached")
    typo = _world_file(tmp_path, "bounds: {x: [0, 6], y: [0, 4]}\nobjects:\n  - {kind: box, x: 2, y: 2, lenght: 1}\n"
                                 "episodes:\n  - {start: [1, 2, 0], goal: [5, 2]}\n")
    assert_one_line_error(cli(*base, str(tmp_path / "e"), "--world", str(typo)), "unknown key 'lenght'")
    assert_one_line_error(cli(*base, str(tmp_path / "f"), "--barrels", "40", "--scenes", "1"),
                          "cannot place 40 barrels 1.0 m apart in forest.spawn_x")
    for path in "abcdef":
        assert not (tmp_path / path).exists()
