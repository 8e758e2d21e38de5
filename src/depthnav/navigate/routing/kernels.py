"""Compiled kernels of the global planner: A* over an occupancy grid's cells and the string
pulling of its cell path.

They redo the pure-Python references in :mod:`.astar` step for step, so they return the same
cells and the same way points: the heap orders its entries by the same key (f, h, cell) as the
reference's ``heapq`` tuples, every cost and heuristic is the same sum of float64 terms in the
same order, and the line-of-sight test samples each segment at the points
:func:`depthnav.navigate.grid.segments_free` samples (``numpy.linspace``'s ``k * step`` with an
exact end). Cells are indexed (i, j) as in :class:`~depthnav.navigate.grid.OccupancyGrid`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

ROOT2 = math.sqrt(2.0)
"""The diagonal step's cost, cells."""
OCTILE = math.sqrt(2.0) - 2.0
"""The octile heuristic's coefficient of min(|di|, |dj|): h = |di| + |dj| + OCTILE min(|di|, |dj|)."""


@njit(cache=True, nogil=True)
def _before(f: float, h: float, n: float, f2: float, h2: float, n2: float) -> bool:
    """Whether the heap entry (f, h, n) comes before (f2, h2, n2): the key compared lexicographically,
    as Python compares the reference's tuples."""
    if f != f2:
        return f < f2
    if h != h2:
        return h < h2
    return n < n2


@njit(cache=True, nogil=True)
def _push(heap: np.ndarray, size: int, f: float, h: float, n: float) -> None:
    """Add the entry (f, h, n) to the binary heap of ``size`` entries, stored as (f, h, cell) in
    ``heap`` [3 k : 3 k + 3] for entry k (room for one more; cells are exact as float64)."""
    k = size
    while k > 0:
        p = (k - 1) >> 1
        if not _before(f, h, n, heap[3 * p], heap[3 * p + 1], heap[3 * p + 2]):
            break
        heap[3 * k], heap[3 * k + 1], heap[3 * k + 2] = heap[3 * p], heap[3 * p + 1], heap[3 * p + 2]
        k = p
    heap[3 * k], heap[3 * k + 1], heap[3 * k + 2] = f, h, n


@njit(cache=True, nogil=True)
def _pop(heap: np.ndarray, size: int) -> int:
    """Remove the first entry of the binary heap of ``size`` entries (size >= 1, see _push); its cell."""
    first = int(heap[2])
    size -= 1
    f, h, n = heap[3 * size], heap[3 * size + 1], heap[3 * size + 2]
    k = 0
    while True:
        c = 2 * k + 1
        if c >= size:
            break
        if c + 1 < size and _before(heap[3 * c + 3], heap[3 * c + 4], heap[3 * c + 5],
                                    heap[3 * c], heap[3 * c + 1], heap[3 * c + 2]):
            c += 1
        if not _before(heap[3 * c], heap[3 * c + 1], heap[3 * c + 2], f, h, n):
            break
        heap[3 * k], heap[3 * k + 1], heap[3 * k + 2] = heap[3 * c], heap[3 * c + 1], heap[3 * c + 2]
        k = c
    heap[3 * k], heap[3 * k + 1], heap[3 * k + 2] = f, h, n
    return first


@njit(cache=True, nogil=True)
def _grown(a: np.ndarray) -> np.ndarray:
    """A copy of ``a`` (m,) float64 with room for 2 m entries."""
    b = np.empty(2 * len(a))
    for k in range(len(a)):
        b[k] = a[k]
    return b


@njit(cache=True, nogil=True)
def _heuristic(u: int, w: int, gi: int, gj: int) -> float:
    """Octile distance, cells, from padded cell index ``u`` (rows of ``w``) to padded (gi, gj)."""
    di = abs(u // w - gi)
    dj = abs(u % w - gj)
    return float(di + dj) + OCTILE * float(min(di, dj))


@njit(cache=True, nogil=True)
def _padded(occupied: np.ndarray) -> np.ndarray:
    """((nx + 2) (ny + 2),) bool: ``occupied`` (nx, ny) inside a border of occupied cells, raveled."""
    nx, ny = occupied.shape
    w = ny + 2
    blocked = np.ones((nx + 2) * w, np.bool_)
    for i in range(nx):
        for j in range(ny):
            blocked[(i + 1) * w + j + 1] = occupied[i, j]
    return blocked


@njit(cache=True, nogil=True)
def _search(blocked: np.ndarray, w: int, source: int, target: int) -> np.ndarray:
    """(cells,) int parent of each padded cell index on the A* tree from ``source`` (-1: none), with
    parent[target] == -2 when ``target`` was not reached."""
    gi, gj = target // w, target % w
    cost = np.full(len(blocked), np.inf)
    parent = np.full(len(blocked), -1, np.int64)
    closed = np.zeros(len(blocked), np.bool_)
    straight = (w, -w, 1, -1)
    diagonal = ((w + 1, w, 1), (w - 1, w, -1), (-w + 1, -w, 1), (-w - 1, -w, -1))
    heap = np.empty(3 * 1024)
    cost[source] = 0.0
    h = _heuristic(source, w, gi, gj)
    _push(heap, 0, h, h, float(source))
    size = 1
    while size > 0:
        u = _pop(heap, size)
        size -= 1
        if closed[u]:
            continue
        if u == target:
            break
        closed[u] = True
        gu = cost[u]
        for k in range(8):
            if k < 4:
                n, g = u + straight[k], gu + 1.0
                cut = False
            else:
                d, a, b = diagonal[k - 4]
                n, g = u + d, gu + ROOT2
                cut = blocked[u + a] or blocked[u + b]
            if blocked[n] or closed[n] or cut or not g < cost[n]:
                continue
            cost[n], parent[n] = g, u
            if 3 * size == len(heap):
                heap = _grown(heap)
            h = _heuristic(n, w, gi, gj)
            _push(heap, size, g + h, h, float(n))
            size += 1
    if cost[target] == np.inf:
        parent[target] = -2
    return parent


@njit(cache=True, nogil=True)
def astar_cells(occupied: np.ndarray, si: int, sj: int, gi: int, gj: int) -> np.ndarray:
    """(K, 2) int cells (i, j) of a shortest 8-connected path from cell (si, sj) to (gi, gj),
    both inside ``occupied`` (nx, ny) bool, or (0, 2) when none exists.

    Straight steps cost 1 and diagonal ones sqrt 2 (cells); a diagonal step may not cut the
    corner of an occupied cell; the heuristic is the octile distance; ties in f go to the
    smaller heuristic, then to the smaller cell index i (ny + 2) + j of the padded grid."""
    w = occupied.shape[1] + 2
    blocked = _padded(occupied)
    source, target = (si + 1) * w + sj + 1, (gi + 1) * w + gj + 1
    parent = _search(blocked, w, source, target)
    if parent[target] == -2:
        return np.empty((0, 2), np.int64)
    count, u = 0, target
    while u != -1:
        count, u = count + 1, parent[u]
    cells = np.empty((count, 2), np.int64)
    u = target
    for k in range(count - 1, -1, -1):
        cells[k, 0], cells[k, 1] = u // w - 1, u % w - 1
        u = parent[u]
    return cells


@njit(cache=True, nogil=True)
def _segment_free(occupied: np.ndarray, ox: float, oy: float, resolution: float, ax: float, ay: float,
                  dx: float, dy: float, t: np.ndarray) -> bool:
    """Whether every point (ax, ay) + t (dx, dy), metres, for t in ``t`` lies in a free cell of the
    grid ``occupied`` (nx, ny) whose cell (0, 0) has its lower corner at (ox, oy)."""
    nx, ny = occupied.shape
    for k in range(len(t)):
        i = np.floor((ax + t[k] * dx - ox) / resolution)
        j = np.floor((ay + t[k] * dy - oy) / resolution)
        if i < 0 or i >= nx or j < 0 or j >= ny or occupied[int(i), int(j)]:
            return False
    return True


@njit(cache=True, nogil=True)
def _samples(points: np.ndarray, a: int, lo: int, hi: int, resolution: float) -> np.ndarray:
    """(n,) fractions along the segments from ``points[a]`` to ``points[lo:hi]`` at which
    ``segments_free`` samples them: ``linspace(0, 1, n)`` with the longest sampled every
    resolution / 2 or finer."""
    longest = 0.0
    for e in range(lo, hi):
        dx, dy = points[e, 0] - points[a, 0], points[e, 1] - points[a, 1]
        longest = max(longest, math.sqrt(dx * dx + dy * dy))
    n = max(int(math.ceil(longest / (resolution / 2))) + 1, 2)
    step = 1.0 / (n - 1)
    t = np.empty(n)
    for k in range(n):
        t[k] = float(k) * step
    t[n - 1] = 1.0
    return t


@njit(cache=True, nogil=True)
def _farthest_visible(occupied: np.ndarray, ox: float, oy: float, resolution: float, points: np.ndarray,
                      a: int) -> int:
    """Index of the farthest point of ``points`` (K, 2), metres, after ``a`` seen from point ``a``,
    checked in chunks of doubling size up to the first chunk with none visible (a + 1 when none is)."""
    best, lo, size = a + 1, a + 1, 1
    while lo < len(points):
        hi = min(lo + size, len(points))
        t = _samples(points, a, lo, hi, resolution)
        seen = -1
        for e in range(hi - 1, lo - 1, -1):
            dx, dy = points[e, 0] - points[a, 0], points[e, 1] - points[a, 1]
            if _segment_free(occupied, ox, oy, resolution, points[a, 0], points[a, 1], dx, dy, t):
                seen = e
                break
        if seen < 0:
            break
        best, lo, size = seen, hi, 2 * size
    return best


@njit(cache=True, nogil=True)
def string_pull(occupied: np.ndarray, ox: float, oy: float, resolution: float, points: np.ndarray) -> np.ndarray:
    """(K',) int indices of the way points kept from the path ``points`` (K, 2), metres (K >= 1), on
    the grid ``occupied`` (nx, ny) with cell (0, 0)'s lower corner at (ox, oy) and cells of side
    ``resolution``: from each kept point, greedily, the farthest later one in sight."""
    kept = np.empty(len(points), np.int64)
    kept[0], count = 0, 1
    while kept[count - 1] < len(points) - 1:
        kept[count] = _farthest_visible(occupied, ox, oy, resolution, points, kept[count - 1])
        count += 1
    return kept[:count].copy()
