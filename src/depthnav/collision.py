"""Pose-wise collision checks of the robot's safety-expanded cylinder, two ways.

- :class:`WorldChecker`: against the scene's true geometry (vertical cylinders), exactly.
- :class:`PerceptionChecker`: the paper's PiPS check against one depth image. The robot's
  cylinder at each pose is projected ("hallucinated") into the image from the camera at the start
  pose. Along a pixel's ray the solid occupies a stretch of depths; the pose collides when any
  observed depth inside the projected region is nearer than the far end of that stretch, i.e. the
  robot would reach into the space an observed surface hides (PiPS treats it as occupied). NaN
  pixels (unknown) and the parts of the robot outside the image are free. Poses with
  x <= min_check_x are not checked (free), as in the paper.

Poses are (x, y, heading) in the robot's start frame, metres and radians.
"""

from __future__ import annotations

import numpy as np

from depthnav.config import CameraConfig, LabelConfig, RobotConfig
from depthnav.objects import SOLID_COLUMNS, SolidChecker, cylinder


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
    (pose, column) query with one lookup. Everything else is precomputed from geometry alone.
    """

    def __init__(self, poses: np.ndarray, robot: RobotConfig, camera: CameraConfig,
                 labels: LabelConfig) -> None:
        """Args:
            poses: (..., 3) poses to check for every image (the departure-angle family).
        """
        poses = np.asarray(poses, dtype=np.float64)
        self.shape = poses.shape[:-1]
        flat = poses.reshape(-1, 3)
        self.width, self.height = camera.width, camera.height
        self.row_order, sorted_s_max = _rows_by_reach(robot, camera)
        self.sorted_s_max = sorted_s_max.astype(np.float32)[:, None]
        s_near, s_far = _column_crossings(flat, robot, camera)  # (P, W), NaN where missed
        checked = flat[:, 0] > labels.min_check_x
        with np.errstate(invalid="ignore"):
            hit = checked[:, None] & (s_far > 0.0)
        pose_idx, col = np.nonzero(hit)
        near = np.maximum(s_near[pose_idx, col], 0.0)
        far = s_far[pose_idx, col]
        # Rows whose band reaches beyond s_near: a prefix of row_order of this length.
        k_near = np.searchsorted(-sorted_s_max, -near, side="left")
        keep = k_near > 0
        self.seg_pose = pose_idx[keep].astype(np.int64)
        self.seg_index = ((k_near[keep] - 1) * camera.width + col[keep]).astype(np.int64)
        self.seg_far = far[keep].astype(np.float32)
        self.n_poses = flat.shape[0]

    def check(self, depth: np.ndarray) -> np.ndarray:
        """Which poses collide with what the depth image shows.

        Args:
            depth: (height, width) z-depth, metres, NaN for unknown.

        Returns:
            bool array of the poses' shape (e.g. (n_angles, n_poses)).
        """
        assert depth.shape == (self.height, self.width), depth.shape
        rows = depth.astype(np.float32)[self.row_order]
        # e: observations inside their row's reach of the height band; NaN and the rest never hit.
        with np.errstate(invalid="ignore"):
            e = np.where(rows < self.sorted_s_max, rows, np.float32(np.inf))
        prefix_min = np.minimum.accumulate(e, axis=0).ravel()
        hits = prefix_min[self.seg_index] < self.seg_far
        counts = np.bincount(self.seg_pose[hits], minlength=self.n_poses)
        return (counts > 0).reshape(self.shape)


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


def _column_crossings(poses: np.ndarray, robot: RobotConfig,
                      camera: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """z-depths where each column's ray enters and leaves each pose's checked circle.

    Args:
        poses: (P, 3) poses.

    Returns:
        (s_near, s_far), each (P, width), NaN where the ray misses the circle.
    """
    radius = checked_radius(robot)
    a = -(np.arange(camera.width, dtype=np.float64) - camera.cx) / camera.fx
    dx = camera.mount_x - poses[:, 0, None]  # optical centre minus the pose's centre
    dy = -poses[:, 1, None]
    # The ray point (mount_x + s, a s) lies on the circle when qa s^2 + 2 qb s + qc = 0.
    qa = 1.0 + a * a
    qb = dx + a * dy
    qc = dx * dx + dy * dy - radius * radius
    disc = qb * qb - qa * qc
    with np.errstate(invalid="ignore"):
        root = np.sqrt(disc)
    return (-qb - root) / qa, (-qb + root) / qa
