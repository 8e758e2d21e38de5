"""The global planner on a known map: A* over an occupancy grid's cells (8-connected, octile
heuristic) with string pulling to a few way points, and the path's length.

:func:`shortest_path` runs the compiled kernels of :mod:`.kernels`; the pure-Python
``_reference`` functions here are what they reproduce exactly (the same cells, the same way
points) and what the tests compare them with."""

from __future__ import annotations

import heapq
import math

import numpy as np

from depthnav.navigate.grid import OccupancyGrid, segments_free
from depthnav.navigate.routing import kernels


def _astar_reference(occupied: np.ndarray, start: tuple[int, int],
                     goal: tuple[int, int]) -> list[tuple[int, int]] | None:
    """The cells of a shortest 8-connected path from ``start`` to ``goal`` (both free), or None.

    Straight steps cost 1 and diagonal ones sqrt 2 (in cells); a diagonal step may not cut the
    corner of an occupied cell. The heuristic is the octile distance; the heap's ties in f go to
    the smaller heuristic, then to the smaller padded cell index."""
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


def _farthest_visible_reference(grid: OccupancyGrid, points: np.ndarray, a: int) -> int:
    """Index of the farthest path point after ``a`` whose segment from point ``a`` stays free
    (a + 1 when none does). Later points are checked in chunks of doubling size up to the first
    chunk with none visible, so each call costs about twice the stretch checked."""
    best, lo, size = a + 1, a + 1, 1
    while lo < len(points):
        hi = min(lo + size, len(points))
        free = segments_free(grid, points[a], points[lo:hi])
        visible = np.flatnonzero(free)
        if not len(visible):
            break
        best = lo + int(visible[-1])
        lo, size = hi, 2 * size
    return best


def _string_pull_reference(grid: OccupancyGrid, points: np.ndarray) -> np.ndarray:
    """The way points (K', 2) kept from the cell path ``points`` (K, 2): from each way point the
    farthest later path point (up to the first chunk with none visible, see
    _farthest_visible_reference) whose straight segment stays in free cells, greedily."""
    kept = [0]
    while kept[-1] < len(points) - 1:
        kept.append(_farthest_visible_reference(grid, points, kept[-1]))
    return points[kept].copy()


def _ends_free(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``start`` and ``goal`` as (2,) float arrays, metres, or None when either is off the free cells."""
    start = np.asarray(start, dtype=float).reshape(2)
    goal = np.asarray(goal, dtype=float).reshape(2)
    return (start, goal) if grid.is_free(start) and grid.is_free(goal) else None


def _path_points(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(K, 2) the cell path ``cells`` (K, 2) as points, metres: start, the inner cells' centres, goal."""
    ij = np.asarray(cells, dtype=float).reshape(-1, 2)
    centres = np.asarray(grid.origin) + (ij + 0.5) * grid.resolution
    return np.concatenate([start[None], centres[1:-1], goal[None]])


def _shortest_path_reference(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """:func:`shortest_path` in pure Python (the reference the compiled one reproduces)."""
    ends = _ends_free(grid, start, goal)
    if ends is None:
        return None
    cells = _astar_reference(grid.occupied, grid.cell(ends[0]), grid.cell(ends[1]))
    if cells is None:
        return None
    return _string_pull_reference(grid, _path_points(grid, *ends, cells))


def shortest_path(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """The shortest path from ``start`` to ``goal`` (x, y), metres, through free cells.

    A* over 8-connected cells (octile heuristic) from start's cell to goal's, then string
    pulling to the way points whose straight segments stay in free cells; both compiled
    (:mod:`.kernels`), the first call of a process loads them from numba's cache.

    Returns:
        (K, 2) way points, metres, the first exactly ``start`` and the last exactly ``goal``
        (K >= 2); None when start or goal lies in an occupied cell (or off the grid) or no path
        exists.
    """
    ends = _ends_free(grid, start, goal)
    if ends is None:
        return None
    occupied = np.ascontiguousarray(grid.occupied, dtype=bool)
    (si, sj), (gi, gj) = grid.cell(ends[0]), grid.cell(ends[1])
    cells = kernels.astar_cells(occupied, si, sj, gi, gj)
    if not len(cells):
        return None
    points = _path_points(grid, *ends, cells)
    ox, oy = (float(v) for v in grid.origin)
    return points[kernels.string_pull(occupied, ox, oy, float(grid.resolution), points)]


def path_length(path: np.ndarray) -> float:
    """Length of the polyline ``path`` (K, 2), metres."""
    path = np.asarray(path, dtype=float)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0
