"""The world benchmark: what the simulator, the sensor and the global planner cost in a sector
world, each beside the implementation it replaced, in the same run.

In ``sector_dense`` (its first episode's world: 12 x 12 m, every object and wall):

- bumper: one pose against the world's solids, the compiled grid-backed :class:`SolidChecker`
  against a loop over every solid in the band with numpy (what it did before);
- footprint distance: the compiled :func:`depthnav.objects.footprint_distance` against the same
  formula in numpy, 40 points against every solid;
- global plan: A* and string pulling on the 5 cm grid of every object, first sector centre to
  last, compiled against the pure-Python reference the tests compare it with;
- render: one 140x120 depth image at random free poses, the analytic ray caster against
  ``mj_multiRay`` (raycast).

Each figure is the median over ``repeats`` rounds of many calls, after a warm-up call, on one
thread. These are simulation and sensing costs, not a planner's: the navigation benchmark
(``bench navigate``) times the planners.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from depthnav import objects
from depthnav.bench_targets import Target, require_count
from depthnav.collision import checked_radius
from depthnav.config import GenerateConfig, NavigateConfig, RobotConfig, load_config
from depthnav.navigate.geometry import World
from depthnav.navigate.grid import OccupancyGrid
from depthnav.navigate.routing.astar import _shortest_path_reference, shortest_path
from depthnav.navigate.drive_parts import scene_mjcf
from depthnav.navigate.worlds import episode_world, sector_layout
from depthnav.sensor import make_renderer

ITEMS = ("bumper", "footprint distance", "global plan", "render")


@dataclass
class WorldBench:
    """Milliseconds per call of each item, now and before, in the same run."""

    solids: int
    repeats: int
    now: dict[str, float] = field(default_factory=dict)
    before: dict[str, float] = field(default_factory=dict)

    def targets(self) -> list[Target]:
        """Issue 20's aims: the bumper at most 50 us a pose in a sector world, a global plan at most
        5 ms on a 12 x 12 m world at 5 cm."""
        return [Target("bumper, one pose in sector_dense", 1000.0 * self.now["bumper"], "<=", 50.0, " us", digits=1),
                Target("global plan, 12 x 12 m at 5 cm", self.now["global plan"], "<=", 5.0, " ms")]


def _bumper_numpy(radius: float, bottom: float, top: float, poses: np.ndarray, solids: np.ndarray) -> np.ndarray:
    """The bumper as it was: every solid in the band tested against every pose with numpy."""
    px, py = poses[..., 0], poses[..., 1]
    hit = np.zeros(px.shape, dtype=bool)
    for kind, x, y, _, _, a, b, yaw in solids[objects.in_band(solids, bottom, top)].tolist():
        if kind == objects.CYLINDER:
            hit |= (px - x) ** 2 + (py - y) ** 2 < (radius + a) ** 2
            continue
        c, s = math.cos(yaw), math.sin(yaw)
        qx = np.maximum(np.abs(c * (px - x) + s * (py - y)) - a, 0.0)
        qy = np.maximum(np.abs(c * (py - y) - s * (px - x)) - b, 0.0)
        hit |= qx * qx + qy * qy < radius * radius
    return hit


def _distance_numpy(solids: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Footprint distances as they were computed: the closed forms, broadcast with numpy."""
    dx = points[..., 0, None] - solids[:, objects.X]
    dy = points[..., 1, None] - solids[:, objects.Y]
    c, s = np.cos(solids[:, objects.YAW]), np.sin(solids[:, objects.YAW])
    qx = np.maximum(np.abs(c * dx + s * dy) - solids[:, objects.HALF_A], 0.0)
    qy = np.maximum(np.abs(c * dy - s * dx) - solids[:, objects.HALF_B], 0.0)
    round_ = np.maximum(np.hypot(dx, dy) - solids[:, objects.HALF_A], 0.0)
    return np.where(solids[:, objects.KIND] == objects.CYLINDER, round_, np.hypot(qx, qy))


def _median_ms(call: Callable[[int], object], calls: int, repeats: int) -> float:
    """Median over ``repeats`` rounds of the mean ms of ``calls`` calls of ``call(i)``."""
    call(0)
    rounds = []
    for _ in range(repeats):
        started = time.perf_counter()
        for i in range(calls):
            call(i)
        rounds.append((time.perf_counter() - started) / calls)
    return 1000.0 * float(np.median(rounds))


def run_benchmark(repeats: int = 7) -> WorldBench:
    """Every item of :data:`ITEMS`, now and before, in ``sector_dense``."""
    require_count("repeats", repeats)
    cfg, embodiment = load_config(NavigateConfig, None, ["world=sector_dense"]), GenerateConfig()
    robot = embodiment.robot
    world = episode_world(cfg, robot, "-", 0, 0)
    bench = WorldBench(len(world.solids), repeats)
    rng = np.random.default_rng(0)
    x0, x1, y0, y1 = world.bounds
    poses = np.stack([rng.uniform(x0, x1, 2000), rng.uniform(y0, y1, 2000), rng.uniform(-math.pi, math.pi, 2000)], -1)
    bumper = objects.SolidChecker(robot.radius, 0.0, robot.height)
    free = poses[~bumper.check(poses, world.solids)]
    assert np.array_equal(bumper.check(poses, world.solids),
                          _bumper_numpy(robot.radius, 0.0, robot.height, poses, world.solids))
    one = lambda i: free[i % len(free)][None]  # noqa: E731
    bench.now["bumper"] = _median_ms(lambda i: bumper.check(one(i), world.solids), 2000, repeats)
    bench.before["bumper"] = _median_ms(
        lambda i: _bumper_numpy(robot.radius, 0.0, robot.height, one(i), world.solids), 200, repeats)
    points = poses[:40, :2]
    bench.now["footprint distance"] = _median_ms(lambda i: objects.footprint_distance(world.solids, points), 200,
                                                 repeats)
    bench.before["footprint distance"] = _median_ms(lambda i: _distance_numpy(world.solids, points), 200, repeats)
    _time_routes(bench, cfg, world.solids, robot)
    _time_renders(bench, world, embodiment, free)
    return bench


def _time_routes(bench: WorldBench, cfg: NavigateConfig, solids: np.ndarray, robot: RobotConfig) -> None:
    """The global plan across the sector world, compiled and reference (identical paths)."""
    layout = sector_layout(cfg, robot)
    resolution = cfg.planner.route.resolution
    grid = OccupancyGrid.from_solids(solids, layout.bounds, resolution, checked_radius(robot),
                                     (robot.floor_tolerance, robot.height))
    start, goal = layout.centres[0], layout.centres[-1]
    path, reference = shortest_path(grid, start, goal), _shortest_path_reference(grid, start, goal)
    assert path is not None and reference is not None and np.array_equal(path, reference)
    bench.now["global plan"] = _median_ms(lambda i: shortest_path(grid, start, goal), 20, bench.repeats)
    bench.before["global plan"] = _median_ms(lambda i: _shortest_path_reference(grid, start, goal), 2, bench.repeats)


def _time_renders(bench: WorldBench, world: World, embodiment: GenerateConfig, free: np.ndarray) -> None:
    """One depth image at the free poses ``free`` (N, 3), analytic and raycast."""
    mjcf = scene_mjcf(world, embodiment)
    renderers = {kind: make_renderer(kind, embodiment.robot, embodiment.camera, 0, mjcf, solids=world.solids)
                 for kind in ("analytic", "raycast")}
    pose = lambda i: tuple(free[i % len(free)])  # noqa: E731
    for slot, kind in (("now", "analytic"), ("before", "raycast")):
        getattr(bench, slot)["render"] = _median_ms(lambda i: renderers[kind].render(None, pose(i)),
                                                    200 if kind == "analytic" else 20, bench.repeats)
    for renderer in renderers.values():
        renderer.close()


def format_report(b: WorldBench) -> str:
    lines = [f"world benchmark: sector_dense ({b.solids} solids), median of {b.repeats} rounds, one thread; "
             "simulation, sensing and the route (not a planner's cost)",
             f"  {'item':<20}{'now ms':>10}{'before ms':>11}{'speed-up':>10}  now / before"]
    how = {"bumper": "compiled grid / numpy loop", "footprint distance": "compiled / numpy",
           "global plan": "compiled A* / Python A*", "render": "analytic / raycast (mj_multiRay)"}
    for item in ITEMS:
        now, before = b.now[item], b.before[item]
        lines.append(f"  {item:<20}{now:>10.4f}{before:>11.4f}{before / now:>9.1f}x  {how[item]}")
    lines.extend(t.line() for t in b.targets())
    return "\n".join(lines)
