"""The global map that learns (``planner.global_map: seen``): the walls, as the floor plan gives
them, and every obstacle cell the robot's own depth images have marked, by the cost map's
marking rules on the global planner's grid, inflated by the checked radius.

Cells are those of :func:`depthnav.navigate.routing.route.known_grid` (the same origin, side and
shape), so a seen grid is the walls' grid with the marked cells added.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from depthnav.collision import checked_radius
from depthnav.config import CameraConfig, RobotConfig
from depthnav.config.planner import CostmapConfig
from depthnav.navigate.geometry import World
from depthnav.navigate.grid import OccupancyGrid
from depthnav.navigate.knowledge import CostMapKnowledge


class SeenMap:
    """The obstacles the robot has seen, on the global grid of ``world``.

    ``costmap`` gives the marking (and clearing) rules; its resolution is replaced by the global
    grid's ``resolution``, metres."""

    def __init__(self, world: World, robot: RobotConfig, camera: CameraConfig, costmap: CostmapConfig,
                 resolution: float) -> None:
        self.robot = robot
        rules = dataclasses.replace(costmap, resolution=resolution)
        self.marks = CostMapKnowledge(robot, camera, world.bounds, rules, margin=0.0)
        self.version = 0
        """Counts the observations that changed the map (a global replan is due only then)."""

    def observe(self, depth: np.ndarray, pose: tuple[float, float, float], t: float = 0.0) -> None:
        """Mark (and clear) the cells of ``depth`` (H, W) metres seen from ``pose`` (x, y,
        heading), at simulated time ``t`` seconds."""
        before = self.marks.inflated.copy()
        self.marks.observe(depth, pose)
        if not np.array_equal(before, self.marks.inflated):
            self.version += 1

    def clear(self) -> None:
        """Forget every marked cell (Nav2's clear-the-costmaps recovery)."""
        self.marks.clear()
        self.version += 1

    def over(self, walls: OccupancyGrid, free_at: tuple[np.ndarray, ...] = ()) -> OccupancyGrid:
        """``walls`` with the seen cells added, each point of ``free_at`` (2,) keeping a disc of
        the checked radius free of seen cells (the robot stands there, or its goal lies there:
        an obstacle seen next to it must not cut it off the map)."""
        nx, ny = walls.occupied.shape
        seen = self.marks.inflated[:nx, :ny].copy()
        res = walls.resolution
        reach = checked_radius(self.robot)
        for point in free_at:
            ci, cj = walls.cell(point)
            r = int(np.ceil(reach / res))
            i0, i1, j0, j1 = max(ci - r, 0), min(ci + r + 1, nx), max(cj - r, 0), min(cj + r + 1, ny)
            if i0 >= i1 or j0 >= j1:
                continue
            gi, gj = np.mgrid[i0:i1, j0:j1]
            seen[gi, gj] &= (gi - ci) ** 2 + (gj - cj) ** 2 > r * r
        return OccupancyGrid(walls.origin, res, walls.occupied | seen)
