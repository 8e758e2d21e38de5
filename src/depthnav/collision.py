"""Pose-wise collision checks of the robot's safety-expanded cylinder, two ways.

- :class:`WorldChecker`: against the scene's true geometry (vertical cylinders), exactly.
- :class:`PerceptionChecker`: the paper's PiPS check against one depth image. The robot's
  cylinder at each pose is projected ("hallucinated") into the image from the camera at the start
  pose. Along a pixel's ray the solid occupies a stretch of depths; the pose collides when any
  observed depth inside the projected region is nearer than the far end of that stretch, i.e. the
  robot would reach into the space an observed surface hides (PiPS treats it as occupied). NaN
  pixels (unknown) and the parts of the robot outside the image are free. Poses with
  x <= min_check_x are not checked (free), as in the paper. A tilted camera (or one outside the
  solid's height band) is checked pixel by pixel under the same rule by :mod:`depthnav.tilted_pips`.

Poses are (x, y, heading) in the robot's start frame, metres and radians.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from depthnav.camera import ray_slopes
from depthnav.config import CameraConfig, LabelConfig, RobotConfig
from depthnav.labels import first_collision
from depthnav.objects import SOLID_COLUMNS, SolidChecker, cylinder
from depthnav.tilted_pips import TiltedPips


def checked_radius(robot: RobotConfig) -> float:
    """Radius of the solid that is checked: the robot's radius plus the safety expansion, metres."""
    return robot.radius + robot.safety_expansion


class WorldChecker:
    """Exact checks of the checked cylinder (floor_tolerance to height above the floor) against
    upright cylindrical obstacles: :class:`depthnav.objects.SolidChecker` on the cans' solids."""

    def __init__(self, robot: RobotConfig) -> None:
        self.solids = SolidChecker(checked_radius(robot), robot.floor_tolerance, robot.height)

    def check(self, poses: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
        """Which poses collide.

        Args:
            poses: (..., 3) poses (x, y, heading).
            obstacles: (n, 4) obstacles (x, y, radius, height).

        Returns:
            (...) bool, True where the checked cylinder overlaps an obstacle.
        """
        cans = [cylinder(x, y, r, h) for x, y, r, h in np.asarray(obstacles, dtype=np.float64).reshape(-1, 4).tolist()]
        return self.solids.check(poses, np.concatenate(cans) if cans else np.zeros((0, len(SOLID_COLUMNS))))


class PerceptionChecker:
    """PiPS checks of a fixed set of poses against depth images from the start pose.

    The robot's cylinder is vertical, so the ray of column u enters and leaves it at z-depths
    s_near(u) and s_far(u) that are the same for every row. Row v sees the solid's height band
    (floor_tolerance to height) up to the z-depth s_max(v) (infinite near the horizon), so along
    that ray the solid spans depths up to min(s_far, s_max(v)) when s_max(v) > s_near. An
    observation d_v collides iff d_v < min(s_far, s_max(v)); with e_v = d_v where d_v < s_max(v)
    (else infinity) that is e_v < s_far. Rows with s_max(v) > s_near form a prefix of the rows
    ordered by decreasing s_max, so one cumulative minimum of e per image answers every
    (pose, column) query with one lookup. Compiled kernels visit, for each pose, only the columns
    whose rays can meet its circle; ``check(first_only=True)`` and :meth:`first_collisions` stop
    each trajectory at its first colliding pose, so every candidate of a replanning is checked in
    one pass. With ``precompute`` (one pose set, many images: the dataset generator) each
    (pose, column) crossing is computed once and an image costs one lookup per crossing.
    """

    def __init__(self, poses: np.ndarray, robot: RobotConfig, camera: CameraConfig,
                 labels: LabelConfig, precompute: bool = False) -> None:
        """Args:
            poses: (..., 3) poses to check for every image (the departure-angle family); the last
                axis before the pose is the trajectory's time axis.
            precompute: compute the crossings once now, for checking many images.
        """
        poses = np.asarray(poses, dtype=np.float64)
        self.shape = poses.shape[:-1]
        self.trajectories = np.ascontiguousarray(poses.reshape(-1, self.shape[-1] if self.shape else 1, 3))
        self.width, self.height = camera.width, camera.height
        inside = robot.floor_tolerance < camera.mount_z < robot.height
        self.tilted = None if camera.level and inside else TiltedPips(
            checked_radius(robot), robot, camera, labels.min_check_x)
        if self.tilted is not None:
            return
        self.row_order, sorted_s_max = _rows_by_reach(robot, camera)
        self.sorted_s_max = sorted_s_max.astype(np.float32)[:, None]
        self.reach = self.sorted_s_max[:, 0].astype(np.float64)
        self.geometry = np.array([camera.mount_x, checked_radius(robot), camera.cx, camera.fx, labels.min_check_x])
        self.column_slopes = ray_slopes(camera)[0]
        self.crossings = (_crossings(self.trajectories, self.reach, self.column_slopes, self.geometry)
                          if precompute else None)

    def _prefix_min(self, depth: np.ndarray) -> np.ndarray:
        """(height, width) float32 cumulative minimum over rows by decreasing reach of the
        observations inside their row's reach of the height band (NaN and the rest: infinity)."""
        assert depth.shape == (self.height, self.width), depth.shape
        rows = depth.astype(np.float32)[self.row_order]
        with np.errstate(invalid="ignore"):
            e = np.where(rows < self.sorted_s_max, rows, np.float32(np.inf))
        return np.minimum.accumulate(e, axis=0)

    def check(self, depth: np.ndarray, first_only: bool = False) -> np.ndarray:
        """Which poses collide with what the depth image shows.

        Args:
            depth: (height, width) z-depth, metres, NaN for unknown.
            first_only: mark only each trajectory's first colliding pose and check none after it
                (all that labels and planners need).

        Returns:
            bool array of the poses' shape (e.g. (n_angles, n_poses)).
        """
        if self.tilted is not None:
            assert depth.shape == (self.height, self.width), depth.shape
            return self.tilted.check(self.trajectories, depth, first_only).reshape(self.shape)
        out = np.zeros(self.trajectories.shape[:2], dtype=np.bool_)
        prefix_min = self._prefix_min(depth)
        if self.crossings is None:
            _pips(self.trajectories, prefix_min, self.reach, self.column_slopes, self.geometry, first_only, out)
        else:
            _lookup(*self.crossings, prefix_min.ravel(), first_only, out)
        return out.reshape(self.shape)

    def first_collisions(self, depth: np.ndarray) -> np.ndarray:
        """(n,) int index of each trajectory's first colliding pose (n_poses when it never
        collides), for poses of shape (n, n_poses, 3)."""
        return first_collision(self.check(depth, first_only=True).reshape(self.trajectories.shape[:2]))


@njit(cache=True, nogil=True, inline="always")
def _columns(x: float, y: float, geometry: np.ndarray, width: int) -> tuple[float, float, float, int, int]:  # pragma: no cover
    """For the pose's centre (x, y): (dx, dy, qc) of the ray-circle quadratic and the column
    range [u_lo, u_hi] whose rays can meet its circle (empty when the pose is not checked)."""
    mount_x, radius, cx, fx, min_check_x = geometry[0], geometry[1], geometry[2], geometry[3], geometry[4]
    dx, dy = mount_x - x, -y  # optical centre minus the pose's centre
    qc = dx * dx + dy * dy - radius * radius
    if not x > min_check_x:
        return dx, dy, qc, 0, -1
    u_lo, u_hi = 0, width - 1
    curve = radius * radius - dx * dx
    if curve < 0.0 and qc > 0.0:
        # Rays of slope a meet the circle where curve a^2 + 2 dx dy a + r^2 - dy^2 >= 0:
        # between the roots; one column of margin each side, the exact test follows.
        half = radius * math.sqrt(qc)
        a1, a2 = (-dx * dy + half) / curve, (-dx * dy - half) / curve
        u_lo = max(0, int(math.floor(cx - max(a1, a2) * fx)) - 1)
        u_hi = min(width - 1, int(math.ceil(cx - min(a1, a2) * fx)) + 1)
    return dx, dy, qc, u_lo, u_hi


@njit(cache=True, nogil=True, inline="always")
def _crossing(dx: float, dy: float, qc: float, a: float, reach: np.ndarray) -> tuple[int, np.float32]:  # pragma: no cover
    """Where the ray of slope ``a`` crosses the circle: (k, s_far), with k the number of rows
    (by decreasing reach) whose band reaches beyond s_near; k = 0 when nothing can collide."""
    qa = 1.0 + a * a
    qb = dx + a * dy
    disc = qb * qb - qa * qc
    if disc < 0.0:
        return 0, np.float32(0.0)
    root = math.sqrt(disc)
    s_far = (-qb + root) / qa
    if not s_far > 0.0:
        return 0, np.float32(0.0)
    near = max((-qb - root) / qa, 0.0)
    lo, hi = 0, reach.shape[0]  # rows whose band reaches beyond near: a prefix
    while lo < hi:
        mid = (lo + hi) // 2
        if reach[mid] > near:
            lo = mid + 1
        else:
            hi = mid
    return lo, np.float32(s_far)


@njit(cache=True, nogil=True)
def _pips(trajectories: np.ndarray, prefix_min: np.ndarray, reach: np.ndarray, slopes: np.ndarray,
          geometry: np.ndarray, first_only: bool, out: np.ndarray) -> None:  # pragma: no cover
    """Mark ``out`` (n, P) where pose (n, P, 3) collides with the image's ``prefix_min``
    (height, width); ``reach`` (height,) is s_max by decreasing reach, ``slopes`` (width,) each
    column's ray slope, ``geometry`` (mount_x, checked radius, cx, fx, min_check_x)."""
    for i in range(trajectories.shape[0]):
        for j in range(trajectories.shape[1]):
            dx, dy, qc, u_lo, u_hi = _columns(trajectories[i, j, 0], trajectories[i, j, 1], geometry, slopes.shape[0])
            for u in range(u_lo, u_hi + 1):
                k, far = _crossing(dx, dy, qc, slopes[u], reach)
                if k > 0 and prefix_min[k - 1, u] < far:
                    out[i, j] = True
                    break
            if first_only and out[i, j]:
                break


@njit(cache=True, nogil=True)
def _crossings(trajectories: np.ndarray, reach: np.ndarray, slopes: np.ndarray,
               geometry: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """Every pose's crossings, pose by pose: (start (n P + 1,) offsets, index (C,) into the
    flattened prefix minimum ((k - 1) width + u), far (C,) float32 s_far)."""
    n, p, width = trajectories.shape[0], trajectories.shape[1], slopes.shape[0]
    start = np.zeros(n * p + 1, dtype=np.int64)
    for fill in range(2):  # count, then fill
        if fill:
            index = np.empty(start[-1], dtype=np.int64)
            far = np.empty(start[-1], dtype=np.float32)
        for i in range(n):
            for j in range(p):
                dx, dy, qc, u_lo, u_hi = _columns(trajectories[i, j, 0], trajectories[i, j, 1], geometry, width)
                c = start[i * p + j]
                for u in range(u_lo, u_hi + 1):
                    k, s_far = _crossing(dx, dy, qc, slopes[u], reach)
                    if k > 0:
                        if fill:
                            index[c], far[c] = (k - 1) * width + u, s_far
                        c += 1
                if not fill:
                    start[i * p + j + 1] = c
    return start, index, far


@njit(cache=True, nogil=True)
def _lookup(start: np.ndarray, index: np.ndarray, far: np.ndarray, prefix_min: np.ndarray, first_only: bool,
            out: np.ndarray) -> None:  # pragma: no cover
    """Mark ``out`` (n, P) from precomputed crossings (see :func:`_crossings`) and the image's
    flattened ``prefix_min``."""
    n, p = out.shape
    for i in range(n):
        for j in range(p):
            for c in range(start[i * p + j], start[i * p + j + 1]):
                if prefix_min[index[c]] < far[c]:
                    out[i, j] = True
                    break
            if first_only and out[i, j]:
                break


def _rows_by_reach(robot: RobotConfig, camera: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """Rows sorted by s_max, the largest z-depth at which the row's ray is still inside the
    checked solid's height band (infinite for rays that never leave it), and those s_max."""
    top, bottom, cam_z = robot.height, robot.floor_tolerance, camera.mount_z
    assert bottom < cam_z < top, "the camera must sit inside the checked solid's height band"
    off = np.arange(camera.height, dtype=np.float64) - camera.cy
    with np.errstate(divide="ignore"):
        s_max = np.where(off < 0, (top - cam_z) * camera.fy / -off,
                         np.where(off > 0, (cam_z - bottom) * camera.fy / off, np.inf))
    order = np.argsort(-s_max, kind="stable")
    return order, s_max[order]
