"""Pose-wise collision checks of the robot's safety-expanded cylinder, two ways.

- :class:`WorldChecker`: against the scene's true geometry (vertical cylinders), exactly.
- :class:`PerceptionChecker`: the paper's PiPS check against one depth image. The robot's
  cylinder at each pose is projected ("hallucinated") into the image from the camera at the start
  pose; a pose collides when any observed depth inside the projected region is nearer than the
  robot's front surface along that pixel's ray. NaN pixels (unknown) and the parts of the robot
  outside the image are free. Poses with x <= min_check_x, and poses whose footprint contains the
  camera's optical centre, are not checked (free).

Poses are (x, y, heading) in the robot's start frame, metres and radians.
"""

from __future__ import annotations

import math

import numpy as np

from depthnav.config import CameraConfig, LabelConfig, RobotConfig


def checked_radius(robot: RobotConfig) -> float:
    """Radius of the solid that is checked: the robot's radius plus the safety expansion, metres."""
    return robot.radius + robot.safety_expansion


class WorldChecker:
    """Exact checks of the checked cylinder (floor_tolerance to height above the floor) against
    upright cylindrical obstacles."""

    def __init__(self, robot: RobotConfig) -> None:
        self.radius = checked_radius(robot)
        self.bottom = robot.floor_tolerance
        self.top = robot.height

    def check(self, poses: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
        """Which poses collide.

        Args:
            poses: (..., 3) poses (x, y, heading).
            obstacles: (n, 4) obstacles (x, y, radius, height).

        Returns:
            (...) bool, True where the checked cylinder overlaps an obstacle.
        """
        poses = np.asarray(poses, dtype=np.float64)
        obstacles = np.asarray(obstacles, dtype=np.float64).reshape(-1, 4)
        tall = obstacles[:, 3] > self.bottom  # shorter obstacles pass under the checked solid
        obstacles = obstacles[tall]
        if obstacles.shape[0] == 0:
            return np.zeros(poses.shape[:-1], dtype=bool)
        dx = poses[..., 0, None] - obstacles[:, 0]
        dy = poses[..., 1, None] - obstacles[:, 1]
        reach = self.radius + obstacles[:, 2]
        return np.any(dx * dx + dy * dy < reach * reach, axis=-1)


class PerceptionChecker:
    """PiPS checks of a fixed set of poses against depth images from the start pose.

    The robot's cylinder is vertical, so along the ray of column u its front surface lies at one
    z-depth s(u) for every row; the rows it covers are those whose ray meets the cylinder between
    floor_tolerance and height, which for a given s is a band around the horizon that only widens
    as s shrinks. Ordering rows by the largest s at which they are covered turns every band into a
    prefix, so one cumulative minimum per image answers every (pose, column) query in O(1).
    Everything except that minimum is precomputed here from geometry alone.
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
        radius = checked_radius(robot)
        top, bottom, cam_z = robot.height, robot.floor_tolerance, camera.mount_z
        assert bottom < cam_z < top, "the camera must sit inside the checked solid's height band"

        # Rows in order of decreasing s_max: the largest z-depth at which a row still sees the
        # solid's height band (infinite for the rows at the horizon).
        rows = np.arange(camera.height, dtype=np.float64)
        off = rows - camera.cy
        with np.errstate(divide="ignore"):
            s_max = np.where(off < 0, (top - cam_z) * camera.fy / -off,
                             np.where(off > 0, (cam_z - bottom) * camera.fy / off, np.inf))
        self.row_order = np.argsort(-s_max, kind="stable")
        sorted_s_max = s_max[self.row_order]

        # Column rays from the optical centre: horizontal direction (1, a_u).
        a = -(np.arange(camera.width, dtype=np.float64) - camera.cx) / camera.fx
        dx = camera.mount_x - flat[:, 0, None]  # (P, 1): optical centre minus pose centre
        dy = -flat[:, 1, None]
        qa = 1.0 + a * a
        qb = dx + a * dy
        qc = dx * dx + dy * dy - radius * radius
        disc = qb * qb - qa * qc
        with np.errstate(invalid="ignore"):
            s_front = (-qb - np.sqrt(disc)) / qa  # (P, W) nearer root
        checked = (flat[:, 0] > labels.min_check_x) & (qc[:, 0] > 0.0)
        hit = checked[:, None] & (disc >= 0.0) & (s_front > 0.0)
        pose_idx, col = np.nonzero(hit)
        s = s_front[pose_idx, col]
        # Number of rows whose band reaches depth s: the length of the prefix to take the min over.
        k = np.searchsorted(-sorted_s_max, -s, side="right")
        keep = k > 0
        self.seg_pose = pose_idx[keep].astype(np.int64)
        self.seg_index = ((k[keep] - 1) * camera.width + col[keep]).astype(np.int64)
        self.seg_depth = s[keep].astype(np.float32)
        self.n_poses = flat.shape[0]

    def check(self, depth: np.ndarray) -> np.ndarray:
        """Which poses collide with what the depth image shows.

        Args:
            depth: (height, width) z-depth, metres, NaN for unknown.

        Returns:
            bool array of the poses' shape (e.g. (n_angles, n_poses)).
        """
        assert depth.shape == (self.height, self.width), depth.shape
        known = np.where(np.isnan(depth), np.float32(np.inf), depth.astype(np.float32))
        prefix_min = np.minimum.accumulate(known[self.row_order], axis=0).ravel()
        hits = prefix_min[self.seg_index] < self.seg_depth
        counts = np.bincount(self.seg_pose[hits], minlength=self.n_poses)
        return (counts > 0).reshape(self.shape)


def hallucinated_depth(pose: tuple[float, float, float], robot: RobotConfig,
                       camera: CameraConfig) -> np.ndarray:
    """The checked cylinder at ``pose`` rendered as a depth image from the start pose, by brute
    force per pixel (for tests and pictures).

    Returns:
        (height, width) float64 z-depth of the cylinder's front surface, NaN where not covered.
    """
    radius = checked_radius(robot)
    out = np.full((camera.height, camera.width), np.nan)
    for u in range(camera.width):
        a = -(u - camera.cx) / camera.fx
        dx, dy = camera.mount_x - pose[0], -pose[1]
        qa, qb, qc = 1 + a * a, dx + a * dy, dx * dx + dy * dy - radius * radius
        disc = qb * qb - qa * qc
        if disc < 0 or qc <= 0:
            continue
        s = (-qb - math.sqrt(disc)) / qa
        if s <= 0:
            continue
        for v in range(camera.height):
            z = camera.mount_z - s * (v - camera.cy) / camera.fy
            if robot.floor_tolerance <= z <= robot.height:
                out[v, u] = s
    return out
