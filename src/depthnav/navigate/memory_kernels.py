"""Compiled kernels of the egocylindrical memory (:mod:`depthnav.navigate.memory`).

Stored points are rows (x, y, z, t) of a float64 array: a world point, metres, and the simulated
time it was last seen, seconds. The cylinder's cells are (column c, row r): column c covers the
azimuths [-pi + c 2 pi / W, -pi + (c + 1) 2 pi / W) about the cylinder's vertical axis (world
axes: azimuth 0 is world +x), row r the slopes (z - centre z) / rho from ``tan_half`` (row 0)
down to ``-tan_half`` (row H - 1), rho being the horizontal distance from the axis; points above
or below the rows are kept in the first or last row. The check reads the stored points by
column and range (:func:`store_points`), each on its own ray (:func:`check_trajectories`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True, nogil=True)
def image_points(depth: np.ndarray, rays: np.ndarray, camera: np.ndarray, pose: np.ndarray, band: np.ndarray,
                 max_distance: float, t: float) -> np.ndarray:  # pragma: no cover
    """(M, 4) the world points (x, y, z, t) of the returns of ``depth`` (H, W) z-depth metres
    (NaN none) whose height lies strictly inside ``band`` (bottom, top) and whose horizontal
    distance from the optical centre is at most ``max_distance``. ``rays`` (H, W, 3) are the
    pixels' robot-frame rays (forward component 1), ``camera`` (mount_x, mount_z, ...) as in
    :func:`keep_seen`, ``pose`` (x, y, cos heading, sin heading)."""
    px, py, c, s = pose[0], pose[1], pose[2], pose[3]
    ox, oy, oz = px + c * camera[0], py + s * camera[0], camera[1]
    out = np.empty((depth.shape[0] * depth.shape[1], 4))
    m = 0
    for v in range(depth.shape[0]):
        for u in range(depth.shape[1]):
            d = np.float64(depth[v, u])
            if not math.isfinite(d):
                continue
            z = oz + d * rays[v, u, 2]
            if not (z > band[0] and z < band[1]):
                continue
            rx, ry = d * rays[v, u, 0], d * rays[v, u, 1]
            wx, wy = c * rx - s * ry, s * rx + c * ry
            if wx * wx + wy * wy > max_distance * max_distance:
                continue
            out[m, 0], out[m, 1], out[m, 2], out[m, 3] = ox + wx, oy + wy, z, t
            m += 1
    return out[:m]


@njit(cache=True, nogil=True, inline="always")
def _free_until(depth: np.ndarray, v: int, u: int, s: float, camera: np.ndarray) -> float:  # pragma: no cover
    """How far pixel (v, u) shows empty space, z-depth metres, for a point at z-depth ``s``: its
    return; with none (NaN), the max range when ``s`` is within the sensor's range, else 0 (a
    point nearer than the min range cannot be seen to be gone)."""
    d = np.float64(depth[v, u])
    if math.isfinite(d):
        return d
    return camera[7] if s >= camera[6] else 0.0


@njit(cache=True, nogil=True)
def keep_seen(points: np.ndarray, depth: np.ndarray, camera: np.ndarray, pose: np.ndarray, t: float,
              max_age: float, tolerance: float) -> np.ndarray:  # pragma: no cover
    """The stored ``points`` (N, 4) that survive the new image ``depth`` (H, W) taken from
    ``pose`` (x, y, cos heading, sin heading) at time ``t``, as a new (K, 4) array.

    Forgotten: points older than ``max_age`` seconds, and points seen gone: inside the image
    (between four pixel centres), every one of the four pixels shows empty space beyond the
    point's z-depth by more than ``tolerance`` metres (:func:`_free_until`). Points the image
    confirms (a neighbour's return within ``tolerance`` of theirs) are stamped ``t``.
    ``camera``: (mount_x, mount_z, cx, cy, fx, fy, min_range, max_range).
    """
    height, width = depth.shape
    px, py, c, s = pose[0], pose[1], pose[2], pose[3]
    out = np.empty_like(points)
    k = 0
    for i in range(points.shape[0]):
        if t - points[i, 3] > max_age:
            continue
        stamp = points[i, 3]
        gx, gy = points[i, 0] - px, points[i, 1] - py
        sd = c * gx + s * gy - camera[0]  # z-depth from the optical centre
        if sd > 0.0:
            ly = -s * gx + c * gy
            u = camera[2] - camera[4] * ly / sd
            v = camera[3] - camera[5] * (points[i, 2] - camera[1]) / sd
            if u >= 0.0 and u <= width - 1 and v >= 0.0 and v <= height - 1:
                u0, v0 = min(int(u), width - 2), min(int(v), height - 2)
                gone, seen = True, False
                for dv in range(2):
                    for du in range(2):
                        free = _free_until(depth, v0 + dv, u0 + du, sd, camera)
                        gone = gone and free > sd + tolerance
                        seen = seen or abs(free - sd) <= tolerance and math.isfinite(depth[v0 + dv, u0 + du])
                if gone:
                    continue
                if seen:
                    stamp = t
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = points[i, 0], points[i, 1], points[i, 2], stamp
        k += 1
    return out[:k]


ATAN = (0.9999994361752158, -0.3333010349970934, 0.1994846840379044, -0.13915581326038, 0.0965565138152439,
        -0.05605442475113781, 0.021940231269550317, -0.004071464430608088)
"""Coefficients of x, x^3, ..., x^15 of an odd polynomial fitted (least squares on 400 Chebyshev
nodes) to arctan on [0, 1]: within 5e-8 rad of it there."""
AZIMUTH_ERROR = 1e-6
"""Bound on |:func:`azimuth` - atan2|, radians, with a margin (the tests measure it)."""


@njit(cache=True, nogil=True, inline="always")
def azimuth(dy: float, dx: float) -> float:  # pragma: no cover
    """atan2(dy, dx) in [-pi, pi] to AZIMUTH_ERROR, radians, at about a third of libm's cost
    (the columns of every stored point are recomputed at every image)."""
    ax, ay = abs(dx), abs(dy)
    steep = ay > ax
    if steep:
        r = ax / ay
    elif ax > 0.0:
        r = ay / ax
    else:
        return 0.0
    r2 = r * r
    c = ATAN
    p = r * (c[0] + r2 * (c[1] + r2 * (c[2] + r2 * (c[3] + r2 * (c[4] + r2 * (c[5] + r2 * (c[6] + r2 * c[7])))))))
    if steep:
        p = 0.5 * math.pi - p
    if dx < 0.0:
        p = math.pi - p
    return -p if dy < 0.0 else p


@njit(cache=True, nogil=True, inline="always")
def _cell(x: float, y: float, z: float, centre: np.ndarray, width: int, height: int,
          tan_half: float) -> tuple[int, int, float]:  # pragma: no cover
    """(column, row, rho) of a world point in the cylinder about ``centre`` (x, y, z)."""
    dx, dy = x - centre[0], y - centre[1]
    rho = math.sqrt(dx * dx + dy * dy)
    col = int((azimuth(dy, dx) + math.pi) * (width / TWO_PI))
    if col >= width:
        col -= width
    slope = (z - centre[2]) / rho if rho > 0.0 else 0.0
    row = int(math.floor((tan_half - slope) / (2.0 * tan_half) * height))
    return col, min(max(row, 0), height - 1), rho


@njit(cache=True, nogil=True)
def cell_ranges(points: np.ndarray, centre: np.ndarray, width: int, height: int,
                tan_half: float) -> np.ndarray:  # pragma: no cover
    """(N, 3) float64 (column, row, rho) of each point (N, 4) in the cylinder about ``centre``."""
    out = np.empty((points.shape[0], 3))
    for i in range(points.shape[0]):
        col, row, rho = _cell(points[i, 0], points[i, 1], points[i, 2], centre, width, height, tan_half)
        out[i, 0], out[i, 1], out[i, 2] = col, row, rho
    return out


@njit(cache=True, nogil=True)
def _nearest_per_cell(points: np.ndarray, centre: np.ndarray, max_distance: float, tan_half: float, width: int,
                      height: int, owner: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """The points (N, 4) that the cylinder about ``centre`` keeps: the nearest of each cell (the
    earlier one on a tie), within ``max_distance`` metres of the axis; as (K,) indices into
    ``points`` with their (K,) columns and ranges. ``owner`` (W H,) int32 is scratch, all -1 on
    entry and on return."""
    n = points.shape[0]
    cells = np.empty(n, dtype=np.int64)
    cols = np.empty(n, dtype=np.int64)
    rhos = np.empty(n)
    for i in range(n):
        col, row, rho = _cell(points[i, 0], points[i, 1], points[i, 2], centre, width, height, tan_half)
        cells[i], cols[i], rhos[i] = -1, col, rho
        if rho > max_distance or rho == 0.0:
            continue
        cells[i] = col * height + row
        held = owner[cells[i]]
        if held < 0 or rho < rhos[held]:
            owner[cells[i]] = i
    kept = np.empty(n, dtype=np.int64)
    k = 0
    for i in range(n):
        if cells[i] >= 0 and owner[cells[i]] == i:
            kept[k] = i
            k += 1
    for i in range(n):
        if cells[i] >= 0:
            owner[cells[i]] = -1
    return kept[:k], cols[kept[:k]], rhos[kept[:k]]


BUCKETS = 4096
"""Range buckets of the points' order within a column: they are sorted by range to
max_distance / BUCKETS metres."""


@njit(cache=True, nogil=True, inline="always")
def _counting_sort(order: np.ndarray, key: np.ndarray, n_keys: int) -> np.ndarray:  # pragma: no cover
    """The indices ``order`` (k,) stably sorted by ``key`` [index] in 0 .. n_keys - 1."""
    start = np.zeros(n_keys + 1, dtype=np.int64)
    for i in order:
        start[key[i] + 1] += 1
    for j in range(n_keys):
        start[j + 1] += start[j]
    out = np.empty_like(order)
    for i in order:
        out[start[key[i]]] = i
        start[key[i]] += 1
    return out


@njit(cache=True, nogil=True)
def store_points(points: np.ndarray, centre: np.ndarray, max_distance: float, tan_half: float, height: int,
                 band: np.ndarray, owner: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """Project ``points`` (N, 4) into the cylinder about ``centre`` (x, y, z) with ``width`` =
    len(owner) / ``height`` columns, keep the nearest point of each cell (the earlier one on a
    tie) within ``max_distance`` metres of the axis, and build the check's view of them.

    Returns:
        points (K, 4) by column, then by range (to max_distance / BUCKETS); start (W + 1,) int64
        each column's first point; rays (K, 4) float64 (rho, ux, uy, reach): horizontal range
        from the axis, unit horizontal direction, and the range at which the point's ray from the
        centre leaves the height ``band`` (bottom, top), metres (infinite for a level ray);
        colmin (W,) float64 each
        column's nearest range (infinity: empty). ``owner`` (W H,) int32 is scratch, all -1.
    """
    width = owner.shape[0] // height
    kept, cols, rhos = _nearest_per_cell(points, centre, max_distance, tan_half, width, height, owner)
    k = kept.shape[0]
    buckets = np.minimum((rhos * (BUCKETS / max_distance)).astype(np.int64), BUCKETS - 1)
    order = _counting_sort(_counting_sort(np.arange(k), buckets, BUCKETS), cols, width)
    start = np.zeros(width + 1, dtype=np.int64)
    for i in range(k):
        start[cols[i] + 1] += 1
    for c in range(width):
        start[c + 1] += start[c]
    out = np.empty((k, 4))
    rays = np.empty((k, 4))
    colmin = np.full(width, np.inf)
    for q in range(k):
        i = order[q]
        out[q] = points[kept[i]]
        rho = rhos[i]
        slope = (out[q, 2] - centre[2]) / rho
        reach = (band[1] - centre[2]) / slope if slope > 0.0 else (
            (centre[2] - band[0]) / -slope if slope < 0.0 else np.inf)
        rays[q, 0], rays[q, 3] = rho, reach
        rays[q, 1], rays[q, 2] = (out[q, 0] - centre[0]) / rho, (out[q, 1] - centre[1]) / rho
        colmin[cols[i]] = min(colmin[cols[i]], rho)
    return out, start, rays, colmin


@njit(cache=True, nogil=True)
def range_table(colmin: np.ndarray) -> np.ndarray:  # pragma: no cover
    """(L, W) float64 sparse table of circular range minima: row l, column c holds the minimum
    of ``colmin`` (W,) over columns c .. c + 2^l - 1 (mod W), with 2^(L - 1) <= W."""
    width = colmin.shape[0]
    levels = 1
    while (1 << levels) <= width:
        levels += 1
    table = np.empty((levels, width))
    table[0] = colmin
    for level in range(1, levels):
        half = 1 << (level - 1)
        for c in range(width):
            table[level, c] = min(table[level - 1, c], table[level - 1, (c + half) % width])
    return table


@njit(cache=True, nogil=True, inline="always")
def _span_min(table: np.ndarray, lo: int, n: int) -> float:  # pragma: no cover
    """Minimum over the n >= 1 columns lo .. lo + n - 1 (mod W) from :func:`range_table`."""
    width = table.shape[1]
    level = 0
    while (2 << level) <= n:
        level += 1
    return min(table[level, lo % width], table[level, (lo + n - (1 << level)) % width])


@njit(cache=True, nogil=True, inline="always")
def _column_hits(q0: int, q1: int, rays: np.ndarray, dx: float, dy: float, qc: float,
                 stop: float) -> bool:  # pragma: no cover
    """Whether one of the points q0 .. q1 - 1 (by range, to a bucket) collides, up to the first
    one at ``stop`` or beyond (the circle's farthest exit plus a bucket); the PiPS rule on the
    point's own ray: the circle spans ranges [s_near, s_far] along it (dx, dy: the axis minus the
    circle's centre, qc: their squared distance minus the radius squared); the point collides
    when it is nearer than s_far and its ray is still inside the height band beyond s_near."""
    for q in range(q0, q1):
        if rays[q, 0] >= stop:
            return False
        qb = dx * rays[q, 1] + dy * rays[q, 2]
        disc = qb * qb - qc
        if disc < 0.0:
            continue
        root = math.sqrt(disc)
        if rays[q, 0] < -qb + root and rays[q, 3] > -qb - root:
            return True
    return False


@njit(cache=True, nogil=True, inline="always")
def _pose_hits(px: float, py: float, start: np.ndarray, rays: np.ndarray, table: np.ndarray,
               geometry: np.ndarray) -> bool:  # pragma: no cover
    """Whether the checked cylinder centred at (px, py) collides with the stored points (see
    :func:`check_trajectories`)."""
    if (px - geometry[3]) ** 2 + (py - geometry[4]) ** 2 <= geometry[5] * geometry[5]:
        return False  # the robot's own place: free
    width, radius, scale = table.shape[1], geometry[2], table.shape[1] / TWO_PI
    dx, dy = geometry[0] - px, geometry[1] - py  # the axis minus the pose's centre
    dist = math.sqrt(dx * dx + dy * dy)
    qc = dist * dist - radius * radius
    margin = 1.0 + 1e-9
    bound = (dist + radius) * margin  # no ray leaves the circle farther out
    theta = math.atan2(-dy, -dx)
    if qc > 0.0:
        half = math.asin(radius / dist)
        lo = int(math.floor((theta - half + math.pi) * scale)) - 1
        n = min(int(math.floor((theta + half + math.pi) * scale)) + 1 - lo + 1, width)
    else:
        lo, n = 0, width
    if _span_min(table, lo % width, n) >= bound:
        return False
    for j in range(lo, lo + n):
        col = j % width
        if table[0, col] >= bound:
            continue
        far_bound = bound
        if qc > 0.0:  # the column's azimuths nearest the circle's direction bound s_far
            off = abs((j + 0.5) / scale - math.pi - theta)
            off = max(off - 0.5 / scale - AZIMUTH_ERROR, 0.0)
            if off >= 0.5 * math.pi or dist * math.sin(off) >= radius:
                continue
            side = dist * math.sin(off)
            far_bound = (dist * math.cos(off) + math.sqrt(radius * radius - side * side)) * margin
        if _column_hits(start[col], start[col + 1], rays, dx, dy, qc, far_bound + geometry[6]):
            return True
    return False


@njit(cache=True, nogil=True)
def check_trajectories(trajectories: np.ndarray, start: np.ndarray, rays: np.ndarray, table: np.ndarray,
                       geometry: np.ndarray, first_only: bool, out: np.ndarray) -> None:  # pragma: no cover
    """Mark ``out`` (n, P) where the world pose (n, P, 3) collides with the stored points, the
    PiPS rule applied to the cylinder (:func:`_column_hits`), visiting only the columns whose
    azimuths can meet the pose's circle and, in each, only the points nearer than its farthest
    exit. ``start`` and ``rays`` are :func:`column_rays`', ``table`` :func:`range_table` of its
    column minima; ``geometry``: (axis x, axis y, checked radius, robot x, robot y, skip
    radius): poses within the skip radius of the robot's position are free. ``first_only``
    stops each trajectory at its first hit."""
    for i in range(trajectories.shape[0]):
        for j in range(trajectories.shape[1]):
            if _pose_hits(trajectories[i, j, 0], trajectories[i, j, 1], start, rays, table, geometry):
                out[i, j] = True
                if first_only:
                    break
