"""The global planner on a known map: an occupancy grid of the floor plan's solids inflated by the
robot's radius, A* over its cells with string pulling to a few way points, and the carrot that
the local planners chase along the resulting path.

Solids are the (n, 8) float arrays of :mod:`depthnav.objects` (kind, x, y, z_bottom, z_top,
half_a, half_b, yaw): kind 0 an upright cylinder of radius half_a, kind 1 an upright box of
half-lengths half_a, half_b turned by yaw. Everything is in the world frame, metres and radians.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from depthnav import objects

@dataclass
class OccupancyGrid:
    """A 2-D occupancy grid: cell [i, j] is the square of side ``resolution`` centred at
    (x0 + (i + 0.5) resolution, y0 + (j + 0.5) resolution)."""

    origin: tuple[float, float]
    """(x0, y0) of cell (0, 0)'s lower corner, metres."""
    resolution: float
    """Cell side, metres."""
    occupied: np.ndarray
    """(nx, ny) bool, True where the robot's centre may not be."""

    @classmethod
    def from_solids(cls, solids: np.ndarray, bounds: tuple[float, float, float, float], resolution: float,
                    inflation: float, band: tuple[float, float] | None = None) -> OccupancyGrid:
        """The grid over ``bounds`` (x_min, x_max, y_min, y_max), metres.

        A cell is occupied when its centre lies within ``inflation`` metres of the footprint of a
        solid reaching into the height band (z_top > bottom and z_bottom < top; None: every
        solid), or within ``inflation`` of the bounds' edge.

        Args:
            solids: (n, 8) solids, world frame.
            resolution: cell side, metres.
            inflation: the robot's checked radius, metres.
            band: (bottom, top) heights the robot occupies, metres.
        """
        x_min, x_max, y_min, y_max = (float(b) for b in bounds)
        nx = max(1, math.ceil((x_max - x_min) / resolution - 1e-9))
        ny = max(1, math.ceil((y_max - y_min) / resolution - 1e-9))
        xs = x_min + (np.arange(nx) + 0.5) * resolution
        ys = y_min + (np.arange(ny) + 0.5) * resolution
        occupied = np.zeros((nx, ny), bool)
        occupied |= ((xs - x_min <= inflation) | (x_max - xs <= inflation))[:, None]
        occupied |= ((ys - y_min <= inflation) | (y_max - ys <= inflation))[None, :]
        solids = np.asarray(solids, dtype=float).reshape(-1, 8)
        if band is not None:
            solids = solids[objects.in_band(solids, *band)]
        for solid in solids:
            reach = objects.footprint_radius(solid[None]) + inflation
            x, y = solid[objects.X], solid[objects.Y]
            i0 = max(0, math.floor((x - reach - x_min) / resolution))
            i1 = min(nx, math.ceil((x + reach - x_min) / resolution) + 1)
            j0 = max(0, math.floor((y - reach - y_min) / resolution))
            j1 = min(ny, math.ceil((y + reach - y_min) / resolution) + 1)
            if i0 >= i1 or j0 >= j1:
                continue
            px, py = np.meshgrid(xs[i0:i1], ys[j0:j1], indexing="ij")
            near = objects.footprint_distance(solid[None], np.stack([px, py], axis=-1))[..., 0] <= inflation
            occupied[i0:i1, j0:j1] |= near
        return cls((x_min, y_min), float(resolution), occupied)

    def cells(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) int cell indices of points (..., 2), metres (may lie outside the grid)."""
        xy = np.asarray(xy, dtype=float)
        return np.floor((xy - np.asarray(self.origin)) / self.resolution).astype(int)

    def cell(self, xy: np.ndarray) -> tuple[int, int]:
        """(i, j) of the cell holding the point ``xy`` (x, y), metres."""
        i, j = self.cells(np.asarray(xy, dtype=float).reshape(2))
        return int(i), int(j)

    def free(self, xy: np.ndarray) -> np.ndarray:
        """(...,) bool for points (..., 2): inside the grid and in a free cell."""
        ij = self.cells(xy)
        nx, ny = self.occupied.shape
        inside = (ij[..., 0] >= 0) & (ij[..., 0] < nx) & (ij[..., 1] >= 0) & (ij[..., 1] < ny)
        out = np.zeros(ij.shape[:-1], bool)
        out[inside] = ~self.occupied[ij[..., 0][inside], ij[..., 1][inside]]
        return out

    def is_free(self, xy: np.ndarray) -> bool:
        """Whether the point ``xy`` (x, y), metres, lies in a free cell of the grid."""
        return bool(self.free(np.asarray(xy, dtype=float).reshape(2)))

    def centre(self, i: int, j: int) -> tuple[float, float]:
        """(x, y) of cell (i, j)'s centre, metres."""
        return (self.origin[0] + (i + 0.5) * self.resolution, self.origin[1] + (j + 0.5) * self.resolution)


def _astar(occupied: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]] | None:
    """The cells of a shortest 8-connected path from ``start`` to ``goal`` (both free), or None.

    Straight steps cost 1 and diagonal ones sqrt 2 (in cells); a diagonal step may not cut the
    corner of an occupied cell. The heuristic is the octile distance."""
    nx, ny = occupied.shape
    w = ny + 2  # a border of occupied cells spares the bounds checks
    blocked = np.pad(occupied, 1, constant_values=True).ravel().tolist()
    gi, gj = goal[0] + 1, goal[1] + 1
    di = np.abs(np.arange(nx + 2) - gi)[:, None]
    dj = np.abs(np.arange(ny + 2) - gj)[None, :]
    heuristic = (di + dj + (math.sqrt(2.0) - 2.0) * np.minimum(di, dj)).ravel().tolist()
    source, target = (start[0] + 1) * w + start[1] + 1, gi * w + gj
    straight = (w, -w, 1, -1)
    diagonal = ((w + 1, w, 1), (w - 1, w, -1), (-w + 1, -w, 1), (-w - 1, -w, -1))
    root2 = math.sqrt(2.0)
    cost = [math.inf] * len(blocked)
    parent = [-1] * len(blocked)
    closed = bytearray(len(blocked))
    cost[source] = 0.0
    heap = [(heuristic[source], heuristic[source], source)]
    pop, push = heapq.heappop, heapq.heappush
    while heap:
        _, _, u = pop(heap)
        if closed[u]:
            continue
        if u == target:
            break
        closed[u] = 1
        gu = cost[u]
        for d in straight:
            n = u + d
            if blocked[n] or closed[n]:
                continue
            g = gu + 1.0
            if g < cost[n]:
                cost[n], parent[n] = g, u
                h = heuristic[n]
                push(heap, (g + h, h, n))
        for d, a, b in diagonal:
            n = u + d
            if blocked[n] or closed[n] or blocked[u + a] or blocked[u + b]:
                continue
            g = gu + root2
            if g < cost[n]:
                cost[n], parent[n] = g, u
                h = heuristic[n]
                push(heap, (g + h, h, n))
    if cost[target] == math.inf:
        return None
    cells = []
    u = target
    while u != -1:
        cells.append((u // w - 1, u % w - 1))
        u = parent[u]
    cells.reverse()
    return cells


def _segments_free(grid: OccupancyGrid, a: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(M,) bool: whether the segment from ``a`` (2,) to each of ``ends`` (M, 2) stays in free
    cells, sampled at least every resolution / 2."""
    longest = float(np.linalg.norm(ends - a, axis=1).max(initial=0.0))
    n = math.ceil(longest / (grid.resolution / 2)) + 1
    t = np.linspace(0.0, 1.0, max(n, 2))
    points = a + t[None, :, None] * (ends - a)[:, None, :]
    return grid.free(points).all(axis=1)


def _farthest_visible(grid: OccupancyGrid, points: np.ndarray, a: int) -> int:
    """Index of the farthest path point after ``a`` whose segment from point ``a`` stays free
    (a + 1 when none does). Later points are checked in chunks of doubling size up to the first
    chunk with none visible, so each call costs about twice the stretch checked."""
    best, lo, size = a + 1, a + 1, 1
    while lo < len(points):
        hi = min(lo + size, len(points))
        free = _segments_free(grid, points[a], points[lo:hi])
        visible = np.flatnonzero(free)
        if not len(visible):
            break
        best = lo + int(visible[-1])
        lo, size = hi, 2 * size
    return best


def _string_pull(grid: OccupancyGrid, points: np.ndarray) -> np.ndarray:
    """The way points (K', 2) kept from the cell path ``points`` (K, 2): from each way point the
    farthest later path point (up to the first chunk with none visible, see _farthest_visible) whose
    straight segment stays in free cells, greedily."""
    kept = [0]
    while kept[-1] < len(points) - 1:
        kept.append(_farthest_visible(grid, points, kept[-1]))
    return points[kept].copy()


def shortest_path(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """The shortest path from ``start`` to ``goal`` (x, y), metres, through free cells.

    A* over 8-connected cells (octile heuristic) from start's cell to goal's, then string
    pulling to the way points whose straight segments stay in free cells.

    Returns:
        (K, 2) way points, metres, the first exactly ``start`` and the last exactly ``goal``
        (K >= 2); None when start or goal lies in an occupied cell (or off the grid) or no path
        exists.
    """
    start = np.asarray(start, dtype=float).reshape(2)
    goal = np.asarray(goal, dtype=float).reshape(2)
    if not (grid.is_free(start) and grid.is_free(goal)):
        return None
    cells = _astar(grid.occupied, grid.cell(start), grid.cell(goal))
    if cells is None:
        return None
    ij = np.asarray(cells, dtype=float).reshape(-1, 2)
    centres = np.asarray(grid.origin) + (ij + 0.5) * grid.resolution
    points = np.concatenate([start[None], centres[1:-1], goal[None]])
    return _string_pull(grid, points)


def path_length(path: np.ndarray) -> float:
    """Length of the polyline ``path`` (K, 2), metres."""
    path = np.asarray(path, dtype=float)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


class Carrot:
    """The point ``lookahead`` metres of arc length ahead of the robot's projection on a path.

    The projection only moves forwards along the path and is searched for only ``window``
    metres ahead of the last one (default: the lookahead), so a path that passes near itself
    does not make it jump."""

    def __init__(self, path: np.ndarray, lookahead: float, window: float | None = None) -> None:
        """``path`` (K, 2) way points, metres; ``lookahead`` and ``window`` metres of arc length."""
        points = np.asarray(path, dtype=float).reshape(-1, 2)
        assert len(points) >= 1, "a path needs at least one point"
        keep = np.concatenate([[True], np.any(np.diff(points, axis=0) != 0.0, axis=1)])
        points = points[keep]
        if len(points) == 1:
            points = np.concatenate([points, points])
        self.path = points
        """(K, 2) the path without repeated points, metres."""
        step = np.diff(points, axis=0)
        self.lengths = np.linalg.norm(step, axis=1)
        """(K - 1,) segment lengths, metres."""
        self.directions = step / np.maximum(self.lengths, 1e-12)[:, None]
        """(K - 1, 2) unit segment directions (zero for a one-point path)."""
        self.arc = np.concatenate([[0.0], np.cumsum(self.lengths)])
        """(K,) arc length at each way point, metres."""
        self.total = float(self.arc[-1])
        self.lookahead = float(lookahead)
        self.window = self.lookahead if window is None else float(window)
        self.progress = 0.0
        """Arc length of the robot's projection on the path, metres (never decreases)."""

    def _segment(self, s: np.ndarray | float) -> np.ndarray:
        """Index of the segment holding arc length ``s`` (the next one at a way point)."""
        k = np.searchsorted(self.arc, s, side="right") - 1
        return np.clip(k, 0, len(self.lengths) - 1)

    def point_at(self, s: np.ndarray | float) -> np.ndarray:
        """(..., 2) the path's point at arc length ``s`` (...,), clipped to the path, metres."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.total)
        k = self._segment(s)
        return self.path[k] + (s - self.arc[k])[..., None] * self.directions[k]

    def update(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project the robot at ``xy`` (x, y), metres, onto the path.

        Returns:
            (carrot (2,), the current segment's start point (2,), its unit direction (2,)): the
            carrot lies ``lookahead`` metres of arc length beyond the projection, at most at the
            path's end.
        """
        xy = np.asarray(xy, dtype=float).reshape(2)
        reach = min(self.progress + self.window, self.total)
        ks = np.arange(int(self._segment(self.progress)), int(self._segment(reach)) + 1)
        along = np.sum((xy - self.path[ks]) * self.directions[ks], axis=1)
        s = np.clip(self.arc[ks] + np.clip(along, 0.0, self.lengths[ks]), self.progress, reach)
        gaps = np.linalg.norm(self.point_at(s) - xy, axis=1)
        self.progress = float(s[int(np.argmin(gaps))])
        k = int(self._segment(self.progress))
        carrot = self.point_at(min(self.progress + self.lookahead, self.total))
        return carrot, self.path[k].copy(), self.directions[k].copy()
