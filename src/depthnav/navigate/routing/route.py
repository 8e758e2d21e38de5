"""Routes: the global planner's path on the map the robot knows (the walls, as a building map is
known), the carrot on it that the local planners aim at, and the shortest path with every
object in place (the reference length of SPL).

All paths are of the robot's centre on occupancy grids inflated by its checked radius, so
their lengths are those a robot of that size could drive.
"""

from __future__ import annotations

import numpy as np

from depthnav.collision import checked_radius
from depthnav.config import RobotConfig
from depthnav.config.planner import RouteConfig
from depthnav.errors import DepthnavError
from depthnav.navigate.grid import OccupancyGrid, segments_free
from depthnav.navigate.routing.astar import path_length, shortest_path
from depthnav.navigate.routing.carrot import Carrot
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
    """What the local planner aims at along the way: the goal itself in the barrel forest, else a
    carrot ``lookahead`` metres ahead along the global path, pulled back along the path until the
    map shows a straight line of sight to it (so it never lies behind a wall next to a door)."""

    SAMPLES = 16
    """Points along the look-ahead stretch tried for the line of sight."""

    def __init__(self, world: World, robot: RobotConfig, cfg: RouteConfig) -> None:
        """``cfg``: the grid's resolution, the carrot's lookahead and the path's wall clearance."""
        resolution, lookahead, clearance = cfg.resolution, cfg.lookahead, cfg.clearance
        self.world, self.robot, self.resolution, self.lookahead = world, robot, resolution, lookahead
        self.clearance = clearance
        self.grid = None if world.direct else known_grid(world, robot, resolution)
        self.path = known_path(world, robot, resolution, clearance)
        self.carrot = Carrot(self.path, lookahead)
        self.replans = 0

    def target(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(target, path segment start, its unit direction) for the robot at ``xy``."""
        if self.world.direct:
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

    def replan(self, xy: np.ndarray) -> None:
        """A new global path from ``xy`` (the paper's recovery when the local planner is stuck)."""
        if self.world.direct:
            return
        try:
            self.path = known_path(self.world, self.robot, self.resolution, self.clearance,
                                   (float(xy[0]), float(xy[1])))
        except DepthnavError:  # the robot stands where the map says it cannot: keep the old path
            return
        self.carrot = Carrot(self.path, self.lookahead)
        self.replans += 1
