"""The compiled (numba) passes of the cost map's ray-traced clearing (the idea of Nav2's obstacle
and voxel layers), one depth image at a time, releasing the GIL.

Height bins. Each cell keeps a bitmask (``voxels``, (nx, ny) uint32) of height bins across the
marking band, ``bottom`` to ``top`` metres: bin k holds ``bottom + k * bin_height`` to
``bottom + (k + 1) * bin_height`` (a height of exactly ``top`` is in the last bin). A marked
point sets the bins from one bin height below it to one above it (two or three bins); a ray
clears, in each cell it crosses, the bins between its heights where it enters and leaves that
cell. So a ray passing over a point (over a low box) or under it (under a table top), even
within the same bin, leaves a bin of it set: a point goes only when rays pass through its own
height, or on both sides of it. A cell is occupied while any of its bins is set.

What a ray clears. Pixel (v, u)'s ray starts at the optical centre and ends at the nearest of:
its return, its cap (the nearest point this image marks within one cell sideways of the ray,
:func:`tube_caps`: the rays that graze a surface or pass beside its silhouette stop where their
neighbours hit it, so the cells the surface only clips are not cleared through their free
part), and ``reach`` metres of ray. Ending at a return or a cap, the cell there is left alone
(Nav2's rule). Three more rules keep what the image cannot vouch for:

- the cells this image marks and their 8 neighbours are not cleared (a surface on a cell
  border marks the cells on both sides of it, seen from one pose or another);
- a column ``e`` columns from the image's side clears nothing nearer than
  ``res * fx / (e + 0.5)`` (z-depth): nearer, what lies within a cell of its ray may lie
  outside the view, where no cap can come from;
- a ray with no return of its own stops at an occupied cell nearer than ``near`` (the
  camera's min_range, z-depth): a surface too near to read gives no return either.

Inflation follows the occupancy exactly: ``counts`` (nx, ny) holds how many occupied cells lie
at the stencil's ``offsets`` (k, 2) around each cell, and ``inflated`` is ``counts > 0``.

An image clears first, then marks (Nav2's order, so what it sees stays marked), and only then
are the cells whose bins all went settled (freed and deflated): a cell cleared and marked
again by the same image never changes its counts. (As an image never clears the cells it marks,
marking first would give the same map.)

All rays of an image column share one direction on the floor, so they cross the same cells
over the same stretches of z-depth: the traversal (Amanatides and Woo's, in the floor plane)
runs once per column, and only the occupied cells on it look at the column's rows.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

HEIGHT_BINS = 16
"""Height bins across the marking band (kept in a uint32 per cell): 2.8 cm each for the default
robot's 3 to 48 cm band, coarser than the rows' spacing (2.2 cm at 3 m), so the rows of an image
leave no bin uncrossed between them."""


@njit(cache=True, nogil=True)
def band_bins(lo: float, hi: float, bottom: float, top: float, bin_height: float,
              bins: int) -> np.uint32:  # pragma: no cover
    """The bitmask of the height bins that heights ``lo`` to ``hi`` metres (lo <= hi) meet
    inside the band ``bottom`` to ``top``; 0 when they miss it."""
    a, b = max(lo, bottom), min(hi, top)
    if not a <= b:
        return np.uint32(0)
    k0 = min(int((a - bottom) / bin_height), bins - 1)
    k1 = min(int((b - bottom) / bin_height), bins - 1)
    upper = np.uint64(1) << np.uint64(k1 + 1)
    lower = np.uint64(1) << np.uint64(k0)
    return np.uint32(upper - lower)


@njit(cache=True, nogil=True)
def point_cell(d: float, ray: np.ndarray, limit: float, mount_x: float, mount_z: float, bottom: float, top: float,
               px: float, py: float, c: float, s: float, x0: float, y0: float, res: float, nx: int,
               ny: int) -> tuple[int, int, float]:  # pragma: no cover
    """The cell (ix, iy) of an (nx, ny) grid that one pixel's return ``d`` metres along ``ray``
    (3,) marks, and the point's height ``z`` metres; ix = -1 when it marks none (no return, or
    beyond ``limit``, outside the band ``bottom`` to ``top``, off the grid). The arithmetic is
    numpy's for the same point, term for term: camera ``(mount_x, 0, mount_z) + d ray`` in the
    robot frame, then the pose (px, py) with heading cosine ``c`` and sine ``s``; a float32
    return is compared with ``limit`` in float32, as numpy compares them."""
    if not (math.isfinite(d) and d <= limit):
        return -1, -1, 0.0
    dist = np.float64(d)
    z = mount_z + dist * ray[2]
    if not (z >= bottom and z <= top):
        return -1, -1, z
    lx, ly = mount_x + dist * ray[0], dist * ray[1]
    ix = math.floor(((px + c * lx - s * ly) - x0) / res)
    iy = math.floor(((py + s * lx + c * ly) - y0) / res)
    if ix < 0 or ix >= nx or iy < 0 or iy >= ny:
        return -1, -1, z
    return ix, iy, z


@njit(cache=True, nogil=True)
def locate(depth: np.ndarray, rays: np.ndarray, limit: float, mount_x: float, mount_z: float, bottom: float,
           top: float, bin_height: float, bins: int, px: float, py: float, c: float, s: float, x0: float,
           y0: float, res: float, cells: np.ndarray, bits: np.ndarray, stamps: np.ndarray,
           look: int) -> None:  # pragma: no cover
    """Find what each pixel of ``depth`` (H, W) metres marks: a return within ``limit`` whose
    point lies between ``bottom`` and ``top`` metres up marks its cell, whose flat index goes to
    ``cells`` (H, W) (-1: nothing), and the bins within one bin height of it, to ``bits``
    (H, W). Every marked cell and its 8 neighbours get ``look`` in ``stamps`` (nx, ny). Each
    pixel's cell is :func:`point_cell`'s, as in the marking without clearing, so both mark the
    same cells."""
    nx, ny = stamps.shape
    last = -1
    for v in range(depth.shape[0]):
        for u in range(depth.shape[1]):
            cells[v, u] = -1
            ix, iy, z = point_cell(depth[v, u], rays[v, u], limit, mount_x, mount_z, bottom, top, px, py, c, s,
                                   x0, y0, res, nx, ny)
            if ix < 0:
                continue
            cells[v, u] = ix * ny + iy
            bits[v, u] = band_bins(z - bin_height, z + bin_height, bottom, top, bin_height, bins)
            if cells[v, u] == last:
                continue
            last = cells[v, u]
            for qx in range(max(ix - 1, 0), min(ix + 2, nx)):
                for qy in range(max(iy - 1, 0), min(iy + 2, ny)):
                    stamps[qx, qy] = look


@njit(cache=True, nogil=True)
def tube_caps(depth: np.ndarray, cells: np.ndarray, fx: float, fy: float, res: float, rows: np.ndarray,
              caps: np.ndarray) -> None:  # pragma: no cover
    """``caps`` (H, W): for each pixel, the nearest depth, metres, of the points this image
    marks (``cells`` (H, W) >= 0) that lie within ``res`` metres sideways of its ray, as the
    image plane measures it at their depth (``res * fx / d`` columns and ``res * fy / d`` rows
    away at most); inf where none. Two passes (along rows into ``rows`` (H, W), then along
    columns): the nearer of two points always reaches farther, so they give the box's minimum."""
    h, w = depth.shape
    rows[:] = math.inf
    caps[:] = math.inf
    for v in range(h):
        for u in range(w):
            if cells[v, u] < 0:
                continue
            d = np.float64(depth[v, u])
            k = int(math.ceil(res * fx / d)) if d > 0.0 else w
            for q in range(max(u - k, 0), min(u + k + 1, w)):
                rows[v, q] = min(rows[v, q], d)
    for v in range(h):
        for u in range(w):
            d = rows[v, u]
            if not d < math.inf:
                continue
            k = int(math.ceil(res * fy / d)) if d > 0.0 else h
            for q in range(max(v - k, 0), min(v + k + 1, h)):
                caps[q, u] = min(caps[q, u], d)


@njit(cache=True, nogil=True)
def _axis(o: float, d: float, origin: float, res: float, i: int) -> tuple[int, float, float]:  # pragma: no cover
    """(step, ray parameter of the first cell border crossed, parameter per cell) along one axis
    for a ray from ``o`` with direction component ``d`` starting in cell ``i``."""
    if d > 0.0:
        return 1, (origin + (i + 1) * res - o) / d, res / d
    if d < 0.0:
        return -1, (origin + i * res - o) / d, -res / d
    return 0, math.inf, math.inf


@njit(cache=True, nogil=True)
def _column_limits(depth: np.ndarray, caps: np.ndarray, rays: np.ndarray, norms: np.ndarray, u: int, reach: float,
                   near: float, mount_z: float, bottom: float, top: float, t_end: np.ndarray, t_stop: np.ndarray,
                   t_near: np.ndarray, hit: np.ndarray) -> float:  # pragma: no cover
    """For each row v of column ``u``: ``t_end`` (the z-depth where its ray ends: return, cap or
    ``reach`` metres of ray), ``hit`` (it ends at a return or a cap), ``t_stop`` (the end or
    where it leaves the band for good, the nearer) and ``t_near`` (``near`` without a return of
    its own, else 0); all (H,). Returns the largest ``t_stop``."""
    farthest = 0.0
    for v in range(depth.shape[0]):
        d = np.float64(depth[v, u])
        t_near[v] = 0.0 if math.isfinite(d) else near
        d = min(d, caps[v, u]) if math.isfinite(d) else caps[v, u]
        t_end[v], hit[v] = reach / norms[v, u], False
        if d < t_end[v]:
            t_end[v], hit[v] = d, True
        b = rays[v, u, 2]
        out = (top - mount_z) / b if b > 0.0 else (bottom - mount_z) / b if b < 0.0 else math.inf
        if b == 0.0 and not bottom <= mount_z <= top:
            out = 0.0
        t_stop[v] = min(t_end[v], out)
        farthest = max(farthest, t_stop[v])
    return farthest


@njit(cache=True, nogil=True)
def _cell_mask(t0: float, t1: float, rays: np.ndarray, u: int, mount_z: float, bottom: float, top: float,
               bin_height: float, bins: int, protected: bool, t_end: np.ndarray, t_stop: np.ndarray,
               t_near: np.ndarray, hit: np.ndarray) -> np.uint32:  # pragma: no cover
    """The bins that the rows of column ``u`` clear in one occupied cell, crossed from z-depth
    ``t0`` to ``t1``; rows with no return that get here before their ``t_near`` stop here
    (``t_stop`` set to ``t0``). ``protected``: the cell is not cleared (0), but rows stop."""
    mask = np.uint32(0)
    for v in range(t_stop.shape[0]):
        if t0 >= t_stop[v]:
            continue
        if t0 < t_near[v]:
            t_stop[v] = t0
            continue
        if protected or (hit[v] and t1 >= t_end[v]):
            continue
        b = rays[v, u, 2]
        z0, z1 = mount_z + t0 * b, mount_z + min(t1, t_stop[v]) * b
        mask |= band_bins(min(z0, z1), max(z0, z1), bottom, top, bin_height, bins)
    return mask


@njit(cache=True, nogil=True)
def clear_image(depth: np.ndarray, rays: np.ndarray, norms: np.ndarray, reach: float, fx: float, mount_x: float,
                mount_z: float, near: float, bottom: float, top: float, bin_height: float, bins: int, px: float,
                py: float, c: float, s: float, x0: float, y0: float, res: float, voxels: np.ndarray,
                stamps: np.ndarray, look: int, caps: np.ndarray, emptied: np.ndarray) -> int:  # pragma: no cover
    """Clear along every pixel's ray of ``depth`` (H, W) metres (z-depth; NaN or inf: no
    return), as the module docstring says: from the optical centre ``(mount_x, 0, mount_z)`` in
    the robot frame, posed at (px, py) with heading cosine ``c`` and sine ``s``, along ``rays``
    (H, W, 3) (forward component 1; ``norms`` (H, W) their lengths), with the caps ``caps``
    (H, W), never beyond ``reach`` metres of ray, sparing the cells stamped ``look`` in
    ``stamps``. A finite depth of 0 or less clears nothing. Writes the flat index of each cell
    whose last bin goes to ``emptied`` and returns how many it wrote."""
    nx, ny = voxels.shape
    h = depth.shape[0]
    t_end, t_stop, t_near, hit = np.empty(h), np.empty(h), np.empty(h), np.empty(h, np.bool_)
    ox, oy = px + c * mount_x, py + s * mount_x
    n_emptied = 0
    for u in range(depth.shape[1]):
        farthest = _column_limits(depth, caps, rays, norms, u, reach, near, mount_z, bottom, top, t_end, t_stop,
                                  t_near, hit)
        dx, dy = c - s * rays[0, u, 1], s + c * rays[0, u, 1]
        t_from = res * fx / (min(u, depth.shape[1] - 1 - u) + 0.5)  # see the docstring
        ix, iy = math.floor((ox - x0) / res), math.floor((oy - y0) / res)
        step_x, next_x, delta_x = _axis(ox, dx, x0, res, ix)
        step_y, next_y, delta_y = _axis(oy, dy, y0, res, iy)
        t0 = 0.0
        while t0 < farthest:
            t1 = min(next_x, next_y)
            if 0 <= ix < nx and 0 <= iy < ny and voxels[ix, iy] != 0:
                spared = stamps[ix, iy] == look or t0 < t_from
                mask = _cell_mask(t0, t1, rays, u, mount_z, bottom, top, bin_height, bins, spared, t_end, t_stop,
                                  t_near, hit)
                if voxels[ix, iy] & mask != 0:
                    voxels[ix, iy] &= ~mask
                    if voxels[ix, iy] == 0:
                        emptied[n_emptied] = ix * ny + iy
                        n_emptied += 1
            if next_x < next_y:
                ix, next_x = ix + step_x, next_x + delta_x
            else:
                iy, next_y = iy + step_y, next_y + delta_y
            t0 = t1
    return n_emptied


@njit(cache=True, nogil=True)
def mark_cells(cells: np.ndarray, bits: np.ndarray, voxels: np.ndarray, occupied: np.ndarray, counts: np.ndarray,
               inflated: np.ndarray, offsets: np.ndarray) -> None:  # pragma: no cover
    """Mark what :func:`locate` found, ``cells`` (H, W) flat indices (-1: nothing) and ``bits``
    (H, W) their bins: the bins in ``voxels`` and, when the cell was not occupied, the cell and
    its stencil at ``offsets`` (k, 2) (``counts`` up by one, ``inflated``)."""
    nx, ny = voxels.shape
    for v in range(cells.shape[0]):
        for u in range(cells.shape[1]):
            if cells[v, u] < 0:
                continue
            ix, iy = cells[v, u] // ny, cells[v, u] % ny
            voxels[ix, iy] |= bits[v, u]
            if occupied[ix, iy]:
                continue
            occupied[ix, iy] = True
            for k in range(offsets.shape[0]):
                qx, qy = ix + offsets[k, 0], iy + offsets[k, 1]
                if 0 <= qx < nx and 0 <= qy < ny:
                    counts[qx, qy] += 1
                    inflated[qx, qy] = True


@njit(cache=True, nogil=True)
def settle(emptied: np.ndarray, n_emptied: int, voxels: np.ndarray, occupied: np.ndarray, counts: np.ndarray,
           inflated: np.ndarray, offsets: np.ndarray) -> None:  # pragma: no cover
    """Free each of the first ``n_emptied`` cells of ``emptied`` (flat indices) whose bins are
    all clear still, and take it off its stencil's ``counts``; a count that reaches 0 deflates
    its cell."""
    nx, ny = voxels.shape
    for n in range(n_emptied):
        ix, iy = emptied[n] // ny, emptied[n] % ny
        if voxels[ix, iy] != 0 or not occupied[ix, iy]:
            continue
        occupied[ix, iy] = False
        for k in range(offsets.shape[0]):
            qx, qy = ix + offsets[k, 0], iy + offsets[k, 1]
            if 0 <= qx < nx and 0 <= qy < ny:
                counts[qx, qy] -= 1
                if counts[qx, qy] == 0:
                    inflated[qx, qy] = False
