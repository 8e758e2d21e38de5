"""The analytic depth renderer: closed-form ray casting of the floor and depthnav's solids,
compiled with numba, with the output contract of :class:`depthnav.sensor.RaycastDepthRenderer`.

It draws what the MuJoCo scenes hold: the floor plane z = 0 (half-size
:data:`depthnav.scene.FLOOR_HALF_SIZE`), upright cylinders (side and both caps) and yawed upright
boxes (all six faces), given as :mod:`depthnav.objects` solids (n, 8); cans (n, 4) are cylinders
from the floor to their height. Each pixel's ray is ``origin + t * ray`` with the ray's forward
component 1, so the parameter t of the nearest surface at t >= 0 is the z-depth.

Exactness. The tests are MuJoCo's own (``ray_plane``, ``ray_box``, ``ray_cylinder`` of
mj_multiRay) written term by term: the same local frames (``geom_xmat`` from the yaw's quaternion
as ``mju_quat2Mat`` builds it), the same face order, the same comparisons and the same
float64 expressions (no fast-math, so no reassociation and no fused multiply-adds), fed with the
same ray vectors and camera origin (computed by the same numpy expressions). What it leaves out
cannot change an answer but by rounding: MuJoCo's bounding-sphere pre-tests (a ray that meets a
solid meets its bounding sphere) and its bounding-angle culling. Semantics that follow from
MuJoCo's tests and are kept: a camera inside a solid sees the solid's far side from within (the
nearest surface at t >= 0); a surface at t = 0 reads 0 m (then NaN below min_range). One quirk
is matched: MuJoCo's compiler replaces the orientation of a geom whose quaternion is within
1e-6 of the identity by its body's (``geom_sameframe``), so a world (compiled MJCF) draws a box
of yaw below about 2e-6 rad unturned, while a mixed model's slots (``place_solids``) keep the
quaternion; :class:`AnalyticDepthRenderer` does each as its mode's raycast model does.

Broad phase. All rays of an image column share one horizontal direction, and all rays of a row
one vertical component. Per column, a solid is a candidate only when its bounding circle and then
its exact footprint meet the column's half-line, entered at a depth within max_range (a farther
solid can only be seen out of range: NaN either way); its vertical faces are solved once for the
column, and the rows that can see it follow from the depth interval and its height band. Its cap
solutions are solved once per row (and the floor's once per row). A pixel tests its column's
candidates in the order of their nearest possible depth and stops at the first that cannot beat
the nearest hit so far. Every bound is widened by MARGIN, far above rounding, so it skips only
tests that cannot pass: the broad phase changes the cost, never an answer.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from depthnav.camera import pixel_rays
from depthnav.config import CameraConfig, RobotConfig
from depthnav.errors import DepthnavError
from depthnav.objects import BOX, CYLINDER, SOLID_COLUMNS

FLOOR_HALF = 50.0
"""Half side of the floor plane, metres: the MJCF floor's (depthnav.scene.FLOOR_HALF_SIZE)."""
MINVAL = 1e-15
"""MuJoCo's mjMINVAL: ray components below it are treated as parallel to a face."""
FRAME_EPS = 1e-6
"""MuJoCo's compiler tolerance below which a geom quaternion counts as the identity."""

# Columns of a primitive row (one per solid): kind, centre (x, y, z), sizes (half_a or radius,
# half_b, half height), the entries m0, m1, m3, m4, m8 of the row-major geom_xmat (the others are
# 0 for an upright solid), and the radius of the bounding circle of the footprint, metres.
P_KIND, P_X, P_Y, P_Z, P_A, P_B, P_H, P_M0, P_M1, P_M3, P_M4, P_M8, P_R = range(13)
N_P = 13


@njit(cache=True, nogil=True)
def primitives(solids: np.ndarray, snap: bool) -> np.ndarray:  # pragma: no cover
    """The primitive rows (k, 13) (see the P_ columns) of solids (m, 8), rows whose kind is NaN
    skipped; ``snap`` treats a box quaternion within FRAME_EPS of the identity as the identity,
    as MuJoCo's compiler does."""
    keep = 0
    for i in range(solids.shape[0]):
        keep += not math.isnan(solids[i, 0])
    out = np.zeros((keep, N_P))
    j = 0
    for i in range(solids.shape[0]):
        kind, z0, z1, a, b = solids[i, 0], solids[i, 3], solids[i, 4], solids[i, 5], solids[i, 6]
        if math.isnan(kind):
            continue
        row = out[j]
        row[P_KIND], row[P_X], row[P_Y], row[P_Z] = kind, solids[i, 1], solids[i, 2], (z1 + z0) / 2
        row[P_A], row[P_H] = a, (z1 - z0) / 2
        row[P_M0], row[P_M1], row[P_M3], row[P_M4], row[P_M8] = 1.0, 0.0, 0.0, 1.0, 1.0
        if kind == CYLINDER:
            row[P_B], row[P_R] = a, a
        else:
            row[P_B], row[P_R] = b, math.sqrt(a * a + b * b)
            w, z = math.cos(solids[i, 7] / 2), math.sin(solids[i, 7] / 2)
            identity = abs(z) < FRAME_EPS and (abs(w - 1) < FRAME_EPS or abs(w + 1) < FRAME_EPS)
            if not (snap and identity):  # mju_quat2Mat of (w, 0, 0, z), term by term
                q00, q33, q03 = w * w, z * z, w * z
                row[P_M0], row[P_M1], row[P_M3] = q00 - q33, 2 * (0.0 - q03), 2 * (0.0 + q03)
                row[P_M4], row[P_M8] = q00 - q33, q00 + q33
        j += 1
    return out


@njit(cache=True, nogil=True)
def _local_origins(prims: np.ndarray, origin: np.ndarray) -> np.ndarray:  # pragma: no cover
    """(k, 3) the camera origin in each primitive's frame: MuJoCo's ray_map of the point."""
    out = np.empty((prims.shape[0], 3))
    for j in range(prims.shape[0]):
        p = prims[j]
        d0, d1, d2 = origin[0] - p[P_X], origin[1] - p[P_Y], origin[2] - p[P_Z]
        out[j, 0] = p[P_M0] * d0 + p[P_M3] * d1 + 0.0 * d2
        out[j, 1] = p[P_M1] * d0 + p[P_M4] * d1 + 0.0 * d2
        out[j, 2] = 0.0 * d0 + 0.0 * d1 + p[P_M8] * d2
    return out


# Layout of a candidate's per-column row: the solutions on the four vertical faces (S0..S3, -1
# where none; a cylinder's round side in S0), the ray's local x and y components, the lower bound
# of its depth on the solid and the first and last image rows that can see the solid.
C_S0, C_LV0, C_LV1, C_LB, C_V0, C_V1 = 0, 4, 5, 6, 7, 8
N_C = 9
MARGIN = 1e-9
"""Relative margin of the broad phase's bounds, far above rounding (about 1e-16)."""


@njit(cache=True, nogil=True, inline="always")
def _grow(lo: float, hi: float) -> tuple[float, float]:  # pragma: no cover
    """The interval [lo, hi] widened by MARGIN (relative, and absolute in metres)."""
    return lo - MARGIN * (1 + abs(lo)), hi + MARGIN * (1 + abs(hi))


@njit(cache=True, nogil=True, inline="always")
def _reaches(p: np.ndarray, origin: np.ndarray, vx: float, vy: float, far: float) -> bool:  # pragma: no cover
    """Whether the half-line origin + t (vx, vy), t >= 0, meets the primitive's bounding circle
    (grown by MARGIN) at a depth t <= ``far``."""
    r = p[P_R] * (1 + MARGIN) + MARGIN
    dx, dy = p[P_X] - origin[0], p[P_Y] - origin[1]
    vv = vx * vx + vy * vy
    along, cross = dx * vx + dy * vy, dx * vy - dy * vx
    reach = r * math.sqrt(vv)
    return cross * cross <= r * r * vv and along >= -reach and (along - reach) / vv <= far


@njit(cache=True, nogil=True)
def _side_faces(p: np.ndarray, lp: np.ndarray, vx: float, vy: float,
                row: np.ndarray) -> tuple[float, float]:  # pragma: no cover
    """Fill a column's row[C_S0:C_LV1 + 1]: MuJoCo's solutions t >= 0 on the vertical faces
    whose horizontal bound holds (the cylinder's ray_quad root; a box's faces x = -a, a, y = -b,
    b) and the ray's local x, y components. Returns the (unwidened) interval of t over which the
    column's horizontal line is inside the footprint (lo > hi when it misses)."""
    row[0] = row[1] = row[2] = row[3] = -1.0
    lv0 = p[P_M0] * vx + p[P_M3] * vy
    lv1 = p[P_M1] * vx + p[P_M4] * vy
    row[C_LV0], row[C_LV1] = lv0, lv1
    if p[P_KIND] == CYLINDER:
        a = lv0 * lv0 + lv1 * lv1
        b = lv0 * lp[0] + lv1 * lp[1]
        c = lp[0] * lp[0] + lp[1] * lp[1] - p[P_A] * p[P_A]
        det = b * b - a * c
        if det < 0 or a < MINVAL:
            return -b / a, -b / a  # a tangent within rounding at most: keep the tangent point
        det = math.sqrt(det)
        x0, x1 = (-b - det) / a, (-b + det) / a
        row[0] = x0 if x0 >= 0 else (x1 if x1 >= 0 else -1.0)
        return x0, x1
    lo, hi = -math.inf, math.inf
    for axis in range(2):
        if axis == 0:
            lv, l, size, other_l, other_lv, other = lv0, lp[0], p[P_A], lp[1], lv1, p[P_B]
        else:
            lv, l, size, other_l, other_lv, other = lv1, lp[1], p[P_B], lp[0], lv0, p[P_A]
        if abs(lv) > MINVAL:
            for k in range(2):
                sol = ((2 * k - 1) * size - l) / lv
                if sol >= 0 and abs(other_l + sol * other_lv) <= other:
                    row[2 * axis + k] = sol
            t0, t1 = (-size - l) / lv, (size - l) / lv
            lo, hi = max(lo, min(t0, t1)), min(hi, max(t0, t1))
        elif abs(l) > size * (1 + MARGIN) + MARGIN:
            return 1.0, -1.0
    return lo, hi


@njit(cache=True, nogil=True)
def _row_span(slopes: np.ndarray, lo: float, hi: float, bottom: float,
              top: float) -> tuple[int, int]:  # pragma: no cover
    """First and last image rows whose rays can meet the solid's height band [bottom, top]
    (relative to the camera, metres) at a depth in [lo, hi] (widened); first > last for none.
    ``slopes`` (height,) decreases down the image."""
    tl, th = max(lo, 0.0), max(hi, 1e-12)
    bottom, top = _grow(bottom, top)
    if tl <= 1e-12:  # the band's slopes seen from its near end at the camera reach infinity
        smin = -math.inf if bottom <= 0 else bottom / th
        smax = math.inf if top >= 0 else top / th
    else:
        smin, smax = min(bottom / tl, bottom / th), max(top / tl, top / th)
    smin, smax = _grow(smin, smax)
    first, last = 0, slopes.shape[0] - 1
    while first <= last and slopes[first] > smax:
        first += 1
    while last >= first and slopes[last] < smin:
        last -= 1
    return first, last


@njit(cache=True, nogil=True)
def _candidates(prims: np.ndarray, lps: np.ndarray, origin: np.ndarray, vx: float, vy: float, far: float,
                slopes: np.ndarray, order: np.ndarray, rows: np.ndarray) -> int:  # pragma: no cover
    """The primitives one column can see: their indices in ``order`` and their per-column rows
    (see the C_ columns) in ``rows``, by increasing depth bound. Returns their number."""
    k = 0
    for j in range(prims.shape[0]):
        p = prims[j]
        if not _reaches(p, origin, vx, vy, far):
            continue
        lo, hi = _side_faces(p, lps[j], vx, vy, rows[k])
        lo, hi = _grow(lo, hi)
        if lo > hi or hi < 0 or lo > far:
            continue
        first, last = _row_span(slopes, lo, hi, p[P_Z] - p[P_H] - origin[2], p[P_Z] + p[P_H] - origin[2])
        if first > last:
            continue
        rows[k, C_LB], rows[k, C_V0], rows[k, C_V1] = max(lo, 0.0), first, last
        order[k] = j
        i = k  # insertion sort by the depth bound
        while i > 0 and rows[i - 1, C_LB] > rows[i, C_LB]:
            for c in range(N_C):
                rows[i - 1, c], rows[i, c] = rows[i, c], rows[i - 1, c]
            order[i - 1], order[i] = order[i], order[i - 1]
            i -= 1
        k += 1
    return k


@njit(cache=True, nogil=True)
def _cap_rows(p: np.ndarray, lp: np.ndarray, slopes: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """MuJoCo's solutions on the primitive's bottom and top faces for every row (height, 2), -1
    where the ray is parallel to them (their t depends on the row alone)."""
    for v in range(slopes.shape[0]):
        lv2 = p[P_M8] * slopes[v]
        for k in range(2):
            out[v, k] = ((2 * k - 1) * p[P_H] - lp[2]) / lv2 if abs(lv2) > MINVAL else -1.0


@njit(cache=True, nogil=True, inline="always")
def _pixel_hit(p: np.ndarray, lp: np.ndarray, row: np.ndarray, caps: np.ndarray,
               vz: float) -> float:  # pragma: no cover
    """The primitive's nearest surface t >= 0 along one pixel's ray (its column's ``row``, its
    row's ``caps``, its vertical component ``vz``), or -1: MuJoCo's face tests."""
    lv2 = p[P_M8] * vz
    half = p[P_H]
    x = -1.0
    for k in range(4):
        sol = row[k]
        if sol >= 0 and abs(lp[2] + sol * lv2) <= half and (x < 0 or sol < x):
            x = sol
    for k in range(2):
        sol = caps[k]
        if sol >= 0:
            p0, p1 = lp[0] + sol * row[C_LV0], lp[1] + sol * row[C_LV1]
            if p[P_KIND] == CYLINDER:
                inside = p0 * p0 + p1 * p1 <= p[P_A] * p[P_A]
            else:
                inside = abs(p0) <= p[P_A] and abs(p1) <= p[P_B]
            if inside and (x < 0 or sol < x):
                x = sol
    return x


@njit(cache=True, nogil=True)
def render_depth(prims: np.ndarray, origin: np.ndarray, columns: np.ndarray, slopes: np.ndarray,
                 min_range: np.float32, max_range: np.float32, out: np.ndarray) -> None:  # pragma: no cover
    """Ray-cast one image into ``out`` (height, width) float32: z-depth in metres of the nearest
    surface, NaN for no hit or a depth outside [min_range, max_range] (compared in float32, as
    :func:`depthnav.sensor.apply_range` does).

    Args:
        prims: (k, 13) primitive rows from :func:`primitives`, world frame.
        origin: (3,) camera origin, metres.
        columns: (width, 3) each column's world-frame ray (its x and y are every row's).
        slopes: (height,) each row's vertical ray component.
    """
    height, width = out.shape
    n = prims.shape[0]
    lps = _local_origins(prims, origin)
    far = float(max_range) * (1 + 1e-6) + 1e-6  # a solid entered beyond it is out of range
    floor = np.empty(height)  # MuJoCo's ray_plane: the floor's t depends on the row alone
    for v in range(height):
        floor[v] = -origin[2] / slopes[v] if slopes[v] <= -MINVAL else -1.0
    caps, ready = np.empty((n, height, 2)), np.zeros(n, dtype=np.bool_)
    order, rows = np.empty(n, dtype=np.int64), np.empty((n, N_C))
    for u in range(width):
        vx, vy = columns[u, 0], columns[u, 1]
        k = _candidates(prims, lps, origin, vx, vy, far, slopes, order, rows)
        for i in range(k):
            if not ready[order[i]]:
                _cap_rows(prims[order[i]], lps[order[i]], slopes, caps[order[i]])
                ready[order[i]] = True
        for v in range(height):
            best = floor[v]
            if best < 0 or abs(origin[0] + best * vx) > FLOOR_HALF or abs(origin[1] + best * vy) > FLOOR_HALF:
                best = -1.0
            for i in range(k):
                if best >= 0 and rows[i, C_LB] > best:
                    break
                if v < rows[i, C_V0] or v > rows[i, C_V1]:
                    continue
                j = order[i]
                t = _pixel_hit(prims[j], lps[j], rows[i], caps[j, v], slopes[v])
                if t >= 0 and (best < 0 or t < best):
                    best = t
            depth = np.float32(best)
            out[v, u] = depth if best >= 0 and depth >= min_range and depth <= max_range else np.nan


def can_solids(obstacles: np.ndarray) -> np.ndarray:
    """Cans (n, 4) of (x, y, radius, height), metres, as cylinder solids (n, 8) standing on the floor."""
    cans = np.asarray(obstacles, dtype=np.float64).reshape(-1, 4)
    out = np.zeros((len(cans), len(SOLID_COLUMNS)))
    out[:, 0] = CYLINDER
    out[:, [1, 2, 5]] = cans[:, [0, 1, 2]]
    out[:, 4] = cans[:, 3]
    return out


def _checked(solids: np.ndarray) -> np.ndarray:
    """Solids (m, 8) as a contiguous float64 array, every kind a cylinder, a box or NaN padding."""
    out = np.ascontiguousarray(solids, dtype=np.float64).reshape(-1, len(SOLID_COLUMNS))
    assert np.isin(out[:, 0], (CYLINDER, BOX)).sum() == (~np.isnan(out[:, 0])).sum(), "unknown solid kind"
    return out


class AnalyticDepthRenderer:
    """Closed-form ray casting of the floor and solids (see the module docstring): the images of
    :class:`depthnav.sensor.RaycastDepthRenderer`, to 1e-5 m on every pixel, without MuJoCo."""

    def __init__(self, robot: RobotConfig, camera: CameraConfig, n_cans: int,
                 solids: np.ndarray | None = None, mixed_objects: int | None = None) -> None:
        """Args:
            n_cans: unused (any number of cans renders); kept for make_renderer's signature.
            solids: (n, 8) a world's solids, rendered as they stand (``render(None, pose)``).
            mixed_objects: with no ``solids``, :meth:`render` takes (m, 8) solids (NaN rows
                skipped); with neither, it takes (n, 4) cans.
        """
        del robot, n_cans  # the robot's own solid is never seen
        if not camera.level:
            raise DepthnavError(f"the analytic renderer draws level cameras only (camera.pitch {camera.pitch:g}, "
                                f"camera.roll {camera.roll:g} rad); use --renderer raycast (same images, no "
                                "OpenGL) or gl for a tilted camera")
        self.camera = camera
        self.mode = "world" if solids is not None else "mixed" if mixed_objects is not None else "cans"
        rays = pixel_rays(camera)
        self.rays = np.ascontiguousarray(rays[0])  # row 0's (width, 3) rays: every row's x and y
        self.slopes = np.ascontiguousarray(rays[:, 0, 2])
        self.range = (np.float32(camera.min_range), np.float32(camera.max_range))
        self.prims = primitives(_checked(np.zeros((0, len(SOLID_COLUMNS))) if solids is None else solids), True)

    def place(self, obstacles: np.ndarray) -> None:
        """Replace the scene: (n, 4) cans in cans mode, else (m, 8) solids (NaN rows skipped)."""
        solids = can_solids(obstacles) if self.mode == "cans" else _checked(obstacles)
        self.prims = primitives(solids, self.mode != "mixed")  # only compiled MJCF snaps frames

    def render(self, obstacles: np.ndarray | None, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
               ) -> np.ndarray:
        """(height, width) float32 z-depth, metres, NaN for no return; pose is the robot's
        (x, y, heading) in metres and radians. ``obstacles`` replaces the scene first (see
        :meth:`place`); None renders it as it is."""
        if obstacles is not None:
            self.place(obstacles)
        x, y, heading = pose
        c, s = math.cos(heading), math.sin(heading)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        # The raycast renderer's expressions, so the rays and origin are the same numbers.
        origin = np.array([x, y, 0.0]) + rot @ np.array([self.camera.mount_x, 0.0, self.camera.mount_z])
        columns = np.ascontiguousarray(self.rays @ rot.T)
        out = np.empty((self.camera.height, self.camera.width), dtype=np.float32)
        render_depth(self.prims, origin, columns, self.slopes, self.range[0], self.range[1], out)
        return out

    def close(self) -> None:
        pass
