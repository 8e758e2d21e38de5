"""Backdrop walls (``scene.backdrop: walls``): room walls behind and beside a scene's objects.

A backdrop is a (3, 8) solids array (:mod:`depthnav.objects` columns), one row per wall of
:data:`depthnav.config.backdrop.BACKDROP_WALLS`, NaN where the wall is absent, in the robot's
start frame (x forward, y left), metres:

- ``back``: a box whose near face is the line x = d, running across the view;
- ``left`` and ``right``: boxes whose near faces are y = d and y = -d, running along x.

Each wall is ``scene.walls.thickness`` thick and ``scene.walls.height`` high, from the floor up,
and runs :data:`WALL_REACH` either way along its length (past every range the camera reads), so
the walls that stand meet in the room's corners and no wall's end is ever seen. Walls are plain
box solids: every renderer draws them and the world checker checks them like any object.

Placement. Each wall's distance d is uniform over the part of its range where the wall keeps
``scene.min_spacing`` from every object's footprint and ``scene.robot_clearance`` from the
robot's safety-expanded start footprint, measured along the wall's normal (the extent of each
footprint on that axis, wherever the object stands along the wall: exact beside the wall,
cautious past its ends). A wall none of whose range qualifies is left out, as is one that its
presence draw leaves out. Objects farther away than a wall stay in the scene, hidden by it.

Randomness. Per wall, in order, one presence draw and one distance draw, both always made, from
the generator given (the generate stage passes the ``generate/backdrop`` stream): the objects
are drawn from their own stream and so are the same with walls and without.
"""

from __future__ import annotations

import numpy as np

from depthnav.config import RobotConfig, SceneConfig
from depthnav.config.backdrop import BACKDROP_WALLS
from depthnav.objects import CYLINDER, HALF_A, HALF_B, KIND, SOLID_COLUMNS, X, Y, YAW, box, cylinder, unpad_solids

WALL_REACH = 20.0
"""Half length of every backdrop wall, metres: the renderers' far plane (the longest camera.max_range)."""


def cans_as_solids(obstacles: np.ndarray) -> np.ndarray:
    """Cans (n, 4) of (x, y, radius, height) as the cylinder solids (n, 8) the world checker
    makes of them (:class:`depthnav.collision.WorldChecker`), metres."""
    cans = np.asarray(obstacles, dtype=np.float64).reshape(-1, 4)
    rows = [cylinder(x, y, r, h) for x, y, r, h in cans.tolist()]
    return np.concatenate(rows) if rows else np.zeros((0, len(SOLID_COLUMNS)))


def footprint_extents(solids: np.ndarray) -> np.ndarray:
    """(m, 4) each solid's footprint extent: x_min, x_max, y_min, y_max, metres (exact for
    cylinders and turned boxes)."""
    solids = unpad_solids(np.asarray(solids, dtype=np.float64).reshape(-1, len(SOLID_COLUMNS)))
    c, s = np.abs(np.cos(solids[:, YAW])), np.abs(np.sin(solids[:, YAW]))
    a, b = solids[:, HALF_A], solids[:, HALF_B]
    round_ = solids[:, KIND] == CYLINDER
    half_x = np.where(round_, a, a * c + b * s)
    half_y = np.where(round_, a, a * s + b * c)
    x, y = solids[:, X], solids[:, Y]
    return np.stack([x - half_x, x + half_x, y - half_y, y + half_y], axis=1)


def normal_extents(solids: np.ndarray) -> np.ndarray:
    """(3, m, 2) each solid's footprint extent [low, high] along each wall's outward normal
    (back: x; left: y; right: -y), metres."""
    e = footprint_extents(solids)
    return np.stack([e[:, [0, 1]], e[:, [2, 3]], -e[:, [3, 2]]])


def free_segments(low: float, high: float, blocked: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The parts of [low, high] outside every closed interval of ``blocked``, in order. A fixed
    range (low == high) gives [(low, low)] when that point is free, else nothing."""
    if low == high:
        return [] if any(a <= low <= b for a, b in blocked) else [(low, low)]
    segments, start = [], low
    for a, b in sorted(blocked):
        if b < start:
            continue
        if a > high:
            break
        if a > start:
            segments.append((start, min(a, high)))
        start = max(start, b)
    if start < high:
        segments.append((start, high))
    return segments


def pick(segments: list[tuple[float, float]], u: float) -> float:
    """The point a share ``u`` in [0, 1) of the way through the segments' total length (their
    first point when they have no length)."""
    total = sum(b - a for a, b in segments)
    left = u * total
    for a, b in segments:
        if left <= b - a:
            return a + left
        left -= b - a
    return segments[-1][1]


def wall_solid(wall: int, distance: float, height: float, thickness: float) -> np.ndarray:
    """The (8,) box of backdrop wall ``wall`` (an index of BACKDROP_WALLS) whose near face is
    ``distance`` from the robot's start, metres."""
    centre = distance + thickness / 2
    if BACKDROP_WALLS[wall] == "back":
        return box(centre, 0.0, thickness, 2 * WALL_REACH, height)[0]
    side = 1.0 if BACKDROP_WALLS[wall] == "left" else -1.0
    return box(0.0, side * centre, 2 * WALL_REACH, thickness, height)[0]


def sample_walls(scene: SceneConfig, robot: RobotConfig, objects: np.ndarray,
                 rng: np.random.Generator) -> np.ndarray:
    """Draw one scene's backdrop (see the module docstring) around its objects.

    Args:
        objects: (m, 8) the scene's object solids (NaN rows skipped), metres.

    Returns:
        (3, 8) the walls in BACKDROP_WALLS order, NaN rows where a wall is absent.
    """
    walls = scene.walls
    out = np.full((len(BACKDROP_WALLS), len(SOLID_COLUMNS)), np.nan)
    extents = normal_extents(objects)
    robot_reach = robot.radius + robot.safety_expansion + scene.robot_clearance
    t, spacing = walls.thickness, scene.min_spacing
    for wall, name in enumerate(BACKDROP_WALLS):
        back = name == "back"
        present = rng.random() < (walls.back_probability if back else walls.side_probability)
        u = rng.random()
        if not present:
            continue
        # the near faces d at which the wall [d, d + t] comes within reach of a footprint
        blocked = [(-robot_reach - t, robot_reach)]
        blocked += [(lo - spacing - t, hi + spacing) for lo, hi in extents[wall].tolist()]
        segments = free_segments(*(walls.back_distance if back else walls.side_distance), blocked)
        if segments:
            out[wall] = wall_solid(wall, pick(segments, u), walls.height, t)
    return out


def with_backdrop(objects: np.ndarray, backdrop: np.ndarray) -> np.ndarray:
    """A scene's solids with its walls after them: (m, 8) objects and (3, 8) backdrop (NaN rows
    dropped) -> (m + walls, 8), what the renderers and the world checker take."""
    objects = np.asarray(objects, dtype=np.float64).reshape(-1, len(SOLID_COLUMNS))
    return np.concatenate([objects, unpad_solids(backdrop)])

