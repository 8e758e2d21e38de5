"""The geometry every navigation family shares: one episode's :class:`World`, the static
:class:`Layout` a world is cut from, boundary walls, and the robot-frame <-> world-frame maps.

Solids are the (n, 8) arrays of :mod:`depthnav.objects`; everything is in metres and radians, the
world frame x forward from the start, y to the left, headings counter-clockwise from +x.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from depthnav import objects


@dataclass
class World:
    """One episode's world, metres and radians, world frame."""

    name: str
    bounds: tuple[float, float, float, float]
    """(x_min, x_max, y_min, y_max): the floor inside the boundary walls."""
    solids: np.ndarray
    """(n, 8) every solid the robot can hit (objects and walls)."""
    walls: np.ndarray
    """(m, 8) the walls alone: the map the robot knows."""
    start: tuple[float, float, float]
    """Start pose (x, y, heading)."""
    goal: tuple[float, float]
    """Goal position (x, y)."""
    direct: bool = False
    """True: the local planners aim at the goal itself (the barrel forest), not at a carrot on
    the global path."""
    kinds: list[str] = field(default_factory=list)
    """The kind of every object (walls excluded), for the pictures and the counts."""
    objects: list[np.ndarray] = field(default_factory=list)
    """Each object's (k, 8) solids (walls excluded), in ``kinds``' order."""
    wall_size: tuple[float, float] = (0.1, 1.0)
    """(thickness, height) of the boundary walls, the first four rows of ``walls``, metres."""
    key: tuple[int, int] | None = None
    """The (barrel count, scene) indices of the episode's random streams (planner sampling,
    sensor noise) when they are not those of its spec: a replayed episode keeps its own."""


@dataclass
class Layout:
    """The static part of a world: its floor, walls and objects."""

    name: str
    bounds: tuple[float, float, float, float]
    """(x_min, x_max, y_min, y_max) of the floor, metres."""
    walls: np.ndarray
    """(m, 8) boundary and interior walls."""
    objects: list[np.ndarray]
    """Each object's (k, 8) solids."""
    kinds: list[str]
    """Each object's kind."""

    @property
    def solids(self) -> np.ndarray:
        """(n, 8) the objects' solids, then the walls'."""
        return with_walls(self.objects, self.walls)


def with_walls(objects: list[np.ndarray], walls: np.ndarray) -> np.ndarray:
    """(n, 8) every solid of a world: each object's (k, 8) solids in order, then the walls'."""
    return np.concatenate(objects + [walls]) if objects else walls


def boundary_walls(bounds: tuple[float, float, float, float], thickness: float, height: float) -> np.ndarray:
    """(4, 8) walls just outside ``bounds``, closed at the corners."""
    x0, x1, y0, y1 = bounds
    t = thickness
    return np.concatenate([
        objects.wall(x0 - t, y0 - t / 2, x1 + t, y0 - t / 2, t, height),
        objects.wall(x0 - t, y1 + t / 2, x1 + t, y1 + t / 2, t, height),
        objects.wall(x0 - t / 2, y0, x0 - t / 2, y1, t, height),
        objects.wall(x1 + t / 2, y0, x1 + t / 2, y1, t, height)])


def to_world(poses: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """Poses (..., 3) in the frame of ``pose`` -> world frame."""
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    out = np.empty_like(poses)
    out[..., 0] = x + c * poses[..., 0] - s * poses[..., 1]
    out[..., 1] = y + s * poses[..., 0] + c * poses[..., 1]
    out[..., 2] = poses[..., 2] + th
    return out


def to_local(poses: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """World poses (..., 3) -> the frame of ``pose``."""
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    dx, dy = poses[..., 0] - x, poses[..., 1] - y
    out = np.empty_like(poses)
    out[..., 0] = c * dx + s * dy
    out[..., 1] = -s * dx + c * dy
    out[..., 2] = poses[..., 2] - th
    return out
