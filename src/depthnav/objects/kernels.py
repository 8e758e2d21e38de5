"""Compiled kernels of the floor checks: the robot's cylinder against solids behind a uniform-grid
broad phase, and footprint distances.

The exact tests repeat :class:`depthnav.objects.SolidChecker`'s float expressions term by term
(no fast-math, so no reassociation or fused multiply-adds): the compiled answers are the numpy
answers bit for bit. The broad phase only skips solids whose tests cannot pass: each solid sits
in every grid cell its footprint's bounding box, grown by the checked radius and a margin far
above rounding, touches; a pose is tested against its own cell's solids only.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from depthnav.objects.solids import CYLINDER

# Row layout of a broad phase's ``table`` (one row per in-band solid).
T_KIND, T_X, T_Y, T_A, T_B, T_COS, T_SIN, T_REACH2 = range(8)
# Layout of a broad phase's ``frame``: the grid's extent, inverse cell size, cells along x and y.
F_X0, F_Y0, F_X1, F_Y1, F_INV, F_NX, F_NY = range(7)


@njit(cache=True, nogil=True)
def _boxes(solids: np.ndarray, radius: float, bottom: float, top: float) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """The in-band solids' test table (m, 8) (see the T_ columns) and their grown bounding
    boxes (m, 4): x_lo, x_hi, y_lo, y_hi, metres (NaN where the solid is not finite)."""
    keep = np.zeros(solids.shape[0], dtype=np.bool_)
    for i in range(solids.shape[0]):
        keep[i] = solids[i, 4] > bottom and solids[i, 3] < top  # z_top > bottom, z_bottom < top
    table = np.empty((keep.sum(), 8))
    bounds = np.empty((table.shape[0], 4))
    j = 0
    for i in range(solids.shape[0]):
        if not keep[i]:
            continue
        kind, x, y, a, b, yaw = solids[i, 0], solids[i, 1], solids[i, 2], solids[i, 5], solids[i, 6], solids[i, 7]
        reach = radius + a
        c, s = math.cos(yaw), math.sin(yaw)
        table[j] = (kind, x, y, a, b, c, s, reach * reach)
        if kind == CYLINDER:
            ex = ey = reach
        else:
            ex = abs(c) * a + abs(s) * b + radius
            ey = abs(s) * a + abs(c) * b + radius
        mx = 1e-6 * (1.0 + abs(x) + ex)
        my = 1e-6 * (1.0 + abs(y) + ey)
        bounds[j] = (x - ex - mx, x + ex + mx, y - ey - my, y + ey + my)
        if not (np.isfinite(bounds[j]).all() and np.isfinite(table[j]).all()):
            bounds[j] = np.nan
        j += 1
    return table, bounds


@njit(cache=True, nogil=True, inline="always")
def _cell(v: float, origin: float, inv: float, n: int) -> int:  # pragma: no cover
    """The grid index of a coordinate ``v`` >= ``origin``: monotone in ``v``, at most n - 1."""
    return min(int((v - origin) * inv), n - 1)


@njit(cache=True, nogil=True)
def _frame(bounds: np.ndarray, finite: np.ndarray) -> np.ndarray:  # pragma: no cover
    """The grid over the finite grown bounding boxes (m, 4): (x0, y0, x1, y1, 1 / side, nx, ny),
    about two cells per box and at most 257 cells a side."""
    frame = np.array([0.0, 0.0, -1.0, -1.0, 1.0, 1.0, 1.0])  # empty: no pose lies inside
    if not finite.any():
        return frame
    x0, x1 = bounds[finite, 0].min(), bounds[finite, 1].max()
    y0, y1 = bounds[finite, 2].min(), bounds[finite, 3].max()
    side = max(math.sqrt((x1 - x0) * (y1 - y0) / (2.0 * finite.sum())), (x1 - x0) / 256.0, (y1 - y0) / 256.0)
    frame[:] = (x0, y0, x1, y1, 1.0 / side, float(int((x1 - x0) / side) + 1), float(int((y1 - y0) / side) + 1))
    return frame


@njit(cache=True, nogil=True)
def broad_phase(solids: np.ndarray, radius: float, bottom: float,
                top: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """A uniform grid of the solids (n, 8) in the open band (bottom, top) for checks of a
    cylinder of ``radius`` (metres).

    Returns:
        table (m, 8) the in-band solids' test terms, frame (7,) the grid (see the F_ indices),
        start (cells + 1,) and items (k,): cell c holds the table rows items[start[c]:start[c+1]]
        (cells numbered ix * ny + iy), always (w,): the rows with non-finite terms, tested
        everywhere.
    """
    table, bounds = _boxes(solids, radius, bottom, top)
    finite = ~np.isnan(bounds[:, 0])
    frame = _frame(bounds, finite)
    x0, y0, inv, nx, ny = frame[F_X0], frame[F_Y0], frame[F_INV], int(frame[F_NX]), int(frame[F_NY])
    rows = np.nonzero(finite)[0]
    cells = np.empty((rows.shape[0], 4), dtype=np.int64)
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for k, j in enumerate(rows):
        cells[k] = (_cell(bounds[j, 0], x0, inv, nx), _cell(bounds[j, 1], x0, inv, nx),
                    _cell(bounds[j, 2], y0, inv, ny), _cell(bounds[j, 3], y0, inv, ny))
        for ix in range(cells[k, 0], cells[k, 1] + 1):
            for iy in range(cells[k, 2], cells[k, 3] + 1):
                start[ix * ny + iy + 1] += 1
    start = np.cumsum(start)
    items = np.empty(start[-1], dtype=np.int64)
    cursor = start[:-1].copy()
    for k, j in enumerate(rows):
        for ix in range(cells[k, 0], cells[k, 1] + 1):
            for iy in range(cells[k, 2], cells[k, 3] + 1):
                items[cursor[ix * ny + iy]] = j
                cursor[ix * ny + iy] += 1
    return table, frame, start, items, np.nonzero(~finite)[0]


@njit(cache=True, nogil=True, inline="always")
def _hits(px: float, py: float, table: np.ndarray, j: int, r2: float) -> bool:  # pragma: no cover
    """SolidChecker's exact test of the pose's centre (px, py) against table row j."""
    dx, dy = px - table[j, T_X], py - table[j, T_Y]
    if table[j, T_KIND] == CYLINDER:
        return dx * dx + dy * dy < table[j, T_REACH2]
    c, s = table[j, T_COS], table[j, T_SIN]
    qx = abs(c * dx + s * dy) - table[j, T_A]
    qy = abs(c * dy - s * dx) - table[j, T_B]
    qx = 0.0 if qx < 0.0 else qx  # np.maximum(q, 0.0), NaN kept
    qy = 0.0 if qy < 0.0 else qy
    return qx * qx + qy * qy < r2


@njit(cache=True, nogil=True)
def check_poses(poses: np.ndarray, radius: float, table: np.ndarray, frame: np.ndarray, start: np.ndarray,
                items: np.ndarray, always: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """Set ``out`` (m,) where pose (m, 3) collides with a solid of the broad phase (see
    :func:`broad_phase`). A pose outside the grid (or not finite) meets no grid solid."""
    r2 = radius * radius
    x0, y0, x1, y1 = frame[F_X0], frame[F_Y0], frame[F_X1], frame[F_Y1]
    inv, nx, ny = frame[F_INV], int(frame[F_NX]), int(frame[F_NY])
    for i in range(poses.shape[0]):
        px, py = poses[i, 0], poses[i, 1]
        hit = False
        for k in range(always.shape[0]):
            if _hits(px, py, table, always[k], r2):
                hit = True
                break
        if not hit and x0 <= px <= x1 and y0 <= py <= y1:
            c = _cell(px, x0, inv, nx) * ny + _cell(py, y0, inv, ny)
            for k in range(start[c], start[c + 1]):
                if _hits(px, py, table, items[k], r2):
                    hit = True
                    break
        out[i] = hit


@njit(cache=True, nogil=True)
def footprint_distances(solids: np.ndarray, points: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """Fill ``out`` (m, n) with the floor distance from point (m, 2) to the footprint of solid
    (n, 8), 0 inside, metres."""
    for j in range(solids.shape[0]):
        round_ = solids[j, 0] == CYLINDER
        x, y, a, b = solids[j, 1], solids[j, 2], solids[j, 5], solids[j, 6]
        c, s = math.cos(solids[j, 7]), math.sin(solids[j, 7])
        for i in range(points.shape[0]):
            dx, dy = points[i, 0] - x, points[i, 1] - y
            if round_:
                d = math.hypot(dx, dy) - a
                out[i, j] = 0.0 if d < 0.0 else d
                continue
            qx = abs(c * dx + s * dy) - a
            qy = abs(c * dy - s * dx) - b
            out[i, j] = math.hypot(0.0 if qx < 0.0 else qx, 0.0 if qy < 0.0 else qy)


@njit(cache=True, nogil=True)
def same_values(a: np.ndarray, b: np.ndarray) -> bool:  # pragma: no cover
    """Whether two arrays of one shape (n, k) hold the same values (NaN equal to NaN)."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if a[i, j] != b[i, j] and not (math.isnan(a[i, j]) and math.isnan(b[i, j])):
                return False
    return True
