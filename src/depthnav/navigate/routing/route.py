"""Routes: the global planner's path on the map the robot knows (the walls, as a building map is
known), the carrot on it that the local planners aim at, and the shortest path with every
object in place (the reference length of SPL).

All paths are of the robot's centre on occupancy grids inflated by its checked radius, so
their lengths are those a robot of that size could drive.
"""

from __future__ import annotations

import time

import numpy as np

from depthnav.collision import checked_radius
from depthnav.config import RobotConfig
from depthnav.config.planner import RouteConfig
from depthnav.errors import DepthnavError
from depthnav.navigate.grid import OccupancyGrid, segments_free
from depthnav.navigate.routing.astar import path_length, shortest_path
from depthnav.navigate.routing.carrot import Carrot
from depthnav.navigate.routing.seen import SeenMap
from depthnav.navigate.geometry import World

_SHORTEST: dict[tuple, float] = {}
_GRIDS: dict[tuple, OccupancyGrid] = {}
GRID_CACHE = 16
"""Grids a process keeps (the last ones built): every episode and pair of a world shares its map."""


def _grid(world: World, solids: np.ndarray, robot: RobotConfig, resolution: float,
          clearance: float = 0.0) -> OccupancyGrid:
    """The grid of ``solids`` over the world's bounds, inflated by the checked radius plus
    ``clearance``; built once per process for the same inputs and shared read-only."""
    inflation, band = checked_radius(robot) + clearance, (robot.floor_tolerance, robot.height)
    key = (np.ascontiguousarray(solids, dtype=float).tobytes(), tuple(world.bounds), resolution, inflation, band)
    grid = _GRIDS.get(key)
    if grid is None:
        grid = OccupancyGrid.from_solids(solids, world.bounds, resolution, inflation, band)
        grid.occupied.flags.writeable = False  # shared: a map that learns must copy it first
        if len(_GRIDS) >= GRID_CACHE:
            _GRIDS.pop(next(iter(_GRIDS)))
        _GRIDS[key] = grid
    return grid


def known_path(world: World, robot: RobotConfig, resolution: float, clearance: float = 0.0,
               start: tuple[float, float] | None = None) -> np.ndarray:
    """(K, 2) the global path from ``start`` (default: the world's) to the goal on the walls-only
    map, ``clearance`` metres further from the walls than the robot's checked radius where it can
    (right at the start and the goal it may be closer); the barrel forest's is the straight line.

    Raises:
        DepthnavError: when the map leaves no way to the goal.
    """
    a = np.array(start if start is not None else world.start[:2], dtype=float)
    goal = np.array(world.goal, dtype=float)
    if world.direct:
        return np.stack([a, goal])
    path = None
    for margin in (clearance, 0.0) if clearance > 0 else (0.0,):
        path = shortest_path(known_grid(world, robot, resolution, margin), a, goal)
        if path is not None:
            break
    if path is None:
        raise DepthnavError(f"world {world.name}: the map's walls leave no way from ({a[0]:.2f}, {a[1]:.2f}) to "
                            f"the goal ({goal[0]:.2f}, {goal[1]:.2f}); check the world's doors")
    return path


def known_grid(world: World, robot: RobotConfig, resolution: float, clearance: float = 0.0) -> OccupancyGrid:
    """The map the robot knows: the walls, inflated by its checked radius plus ``clearance``."""
    return _grid(world, world.walls, robot, resolution, clearance)


def shortest_length(world: World, robot: RobotConfig, resolution: float) -> float:
    """Length of the shortest path from start to goal with every object in place, metres (NaN
    when the objects block every way)."""
    key = (world.name, world.start[:2], world.goal, world.solids.tobytes(), checked_radius(robot), resolution)
    if key not in _SHORTEST:
        path = shortest_path(_grid(world, world.solids, robot, resolution), np.array(world.start[:2]),
                             np.array(world.goal))
        _SHORTEST[key] = path_length(path) if path is not None else float("nan")
    return _SHORTEST[key]


class Route:
    """What the local planner aims at along the way: the goal itself in the barrel forest (on the
    walls-only map), else a carrot ``lookahead`` metres ahead along the global path, pulled back
    along the path until the map shows a straight line of sight to it (so it never lies behind a
    wall next to a door).

    With a :class:`SeenMap` (``planner.global_map: seen``) the map is the walls and what the
    robot has seen, in every world the forest included, and the path is planned again every
    ``replan_period`` simulated seconds once the map has changed, and whenever the episode asks
    (:meth:`replan`)."""

    SAMPLES = 16
    """Points along the look-ahead stretch tried for the line of sight."""

    def __init__(self, world: World, robot: RobotConfig, cfg: RouteConfig, seen: SeenMap | None = None) -> None:
        """``cfg``: the grid's resolution, the carrot's lookahead, the path's wall clearance and
        the replanning period."""
        resolution, lookahead, clearance = cfg.resolution, cfg.lookahead, cfg.clearance
        self.world, self.robot, self.resolution, self.lookahead = world, robot, resolution, lookahead
        self.clearance, self.period, self.seen = clearance, cfg.replan_period, seen
        self.routed = not world.direct or seen is not None
        """Whether the target is a carrot on a global path (False: the forest's goal itself)."""
        self.grid = known_grid(world, robot, resolution) if self.routed else None
        self.path = known_path(world, robot, resolution, clearance)
        self.carrot = Carrot(self.path, lookahead)
        self.plan_seconds: list[float] = []
        """Wall seconds of each global replan (the first plan, made before the episode, apart)."""
        self._planned = (0.0, 0)  # (simulated time, the seen map's version) of the last plan
        self._from = np.asarray(world.start[:2], dtype=float)  # where the last plan started

    def target(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(target, path segment start, its unit direction) for the robot at ``xy``."""
        if not self.routed:
            start, goal = self.path[0], self.path[-1]
            return goal, start, goal - start
        xy = np.asarray(xy, dtype=float)
        carrot, origin, direction = self.carrot.update(xy)
        assert self.grid is not None
        if self.grid.is_free(xy) and not segments_free(self.grid, xy, carrot[None])[0]:
            s = self.carrot.progress + np.linspace(self.lookahead, 0.0, self.SAMPLES)
            points = self.carrot.point_at(s)
            seen = np.flatnonzero(segments_free(self.grid, xy, points))
            if len(seen):
                carrot = points[seen[0]]
        return carrot, origin, direction

    def observe(self, depth: np.ndarray, pose: tuple[float, float, float], t: float) -> None:
        """Hand a depth image (H, W) metres taken at ``pose`` to the seen map, if any."""
        if self.seen is not None:
            self.seen.observe(depth, pose, t)

    def due(self, t: float) -> bool:
        """Whether the period has passed since the last plan and the seen map has changed."""
        return (self.seen is not None and t - self._planned[0] >= self.period - 1e-9
                and self.seen.version != self._planned[1])

    def stale(self, xy: np.ndarray) -> bool:
        """Whether a plan from ``xy`` could differ from the last: the seen map has changed since,
        or the robot has moved a cell or more."""
        if self.seen is None:
            return False
        moved = float(np.hypot(*(np.asarray(xy, dtype=float)[:2] - self._from)))
        return self.seen.version != self._planned[1] or moved >= self.resolution

    def replan(self, xy: np.ndarray, t: float = 0.0) -> bool:
        """A new global path from ``xy`` at simulated time ``t``: on the walls (the paper's
        recovery when the local planner is stuck), or on the walls and the seen cells; the old
        path is kept when the map leaves no way. Returns whether a plan was made."""
        if not self.routed:
            return False
        t0 = time.perf_counter()
        a = (float(xy[0]), float(xy[1]))
        if self.seen is None:
            try:
                path = known_path(self.world, self.robot, self.resolution, self.clearance, a)
            except DepthnavError:  # the robot stands where the map says it cannot: keep the old path
                path = None
        else:
            path = self._seen_path(np.asarray(a))
            self._planned, self._from = (t, self.seen.version), np.asarray(a)
        if path is not None:
            self.path = path
            self.carrot = Carrot(self.path, self.lookahead)
        self.plan_seconds.append(time.perf_counter() - t0)
        return path is not None

    def _seen_path(self, a: np.ndarray) -> np.ndarray | None:
        """The shortest path from ``a`` on the walls with the seen cells (first with the walls'
        clearance, then without); the walls alone when what was seen blocks every way (it may
        be gone by the time the robot gets there)."""
        assert self.seen is not None
        goal = np.array(self.world.goal, dtype=float)
        grids = [self.seen.over(known_grid(self.world, self.robot, self.resolution, margin), (a, goal))
                 for margin in dict.fromkeys((self.clearance, 0.0))]
        for grid in grids:
            path = shortest_path(grid, a, goal)
            if path is not None:
                self.grid = grids[-1]
                return path
        self.grid = known_grid(self.world, self.robot, self.resolution)
        return shortest_path(self.grid, a, goal)
