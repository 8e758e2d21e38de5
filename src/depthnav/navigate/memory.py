"""An egocentric cylindrical memory for perception-space checks (the idea of the ivaROS
``egocylindrical`` and ``pips_egocylindrical`` packages, written from their description).

PiPS on the newest depth image (:class:`depthnav.navigate.knowledge.PerceptionKnowledge`) sees
only the camera's 54 deg field of view beyond its 0.4 m min range: an object that has just left
the image is free space to it. :class:`EgocylindricalKnowledge` keeps every image's returns in a
360 deg range image around the robot and runs the same PiPS rule on it.

Frame. The cylinder's vertical axis passes through the camera's optical centre at the newest
image's pose, its rows (slopes (z - camera height) / rho, rho the horizontal range from the axis,
evenly over the vertical field of view) are centred on the camera's height, and its columns are
world azimuths (column 0 starts at -pi, world -x): a turn in place moves no point between
columns, and inside the camera's view the cylinder's rays from its centre are the camera's.

Storage. One world point (x, y, z) per cell, with the time it was last seen: only returns
strictly inside the checked solid's height band (floor_tolerance to the robot's height), the only
ones PiPS can collide with. Points above or below the rows are kept in the first or last row. At
the default 2048 x 320 a cell (3.1 mrad by 6.3e-3 in slope) is finer than the camera's pixel
(5.8 to 7.2 mrad), so an image's returns get a cell each; 1024 x 160 already merges some.

Update (``observe``). (1) Forgetting: points older than ``max_age`` seconds, and points the new
image shows gone: they project inside it and all four pixels around them show empty space more
than ``clear_tolerance`` beyond them (a farther return, or no return while the point lies within
the sensor's range; no return never clears a point nearer than the min range, which the camera
cannot see). Points the image confirms (a pixel's return within ``clear_tolerance``) are stamped
with its time. (2) Insertion: the new image's band returns are added. (3) Propagation: every
point is projected into the cylinder about the new centre; the nearest of each cell is kept (the
new image's on a tie) and points farther than ``max_distance`` from the axis are dropped. Points
stay in the world frame, so the robot's motion (exact odometry here) moves them exactly.

The check: the camera check's PiPS rule on the cylinder. Along a stored point's ray from the
centre (horizontal direction u, the point at range rho), the checked circle at a pose spans the
ranges [s_near, s_far], and the ray stays inside the checked height band up to the range
reach; the pose collides when rho < s_far and reach > s_near: the robot would reach into space
that the stored surface hides. Empty cells are free. Each point is tested on its own ray, as the
camera check tests each return on its pixel's ray, so on one image the two agree exactly (the
tests show it). Points are ordered by column and then range; a pose visits only the columns
whose azimuths can meet its circle (none when a sparse table of column minima shows nothing
nearer than its far side) and, in each, the points nearer than the circle's farthest exit.
Poses within ``labels.min_check_x`` of the newest image's robot position are free (the robot
stands there: the camera check's x <= min_check_x rule, made round, so that trajectories
turning back beside the robot are still checked).
"""

from __future__ import annotations

import math

import numpy as np

from depthnav.camera import pixel_rays
from depthnav.collision import checked_radius
from depthnav.config import CameraConfig, LabelConfig, RobotConfig
from depthnav.config.planner import EgocylindricalConfig
from depthnav.labels import first_collision
from depthnav.navigate.memory_kernels import (BUCKETS, cell_ranges, check_trajectories, image_points, keep_seen,
                                              range_table, store_points)


class EgocylindricalKnowledge:
    """PiPS checks against a 360 deg range image of every depth image so far (module docstring).

    Attributes beside ``depth``, ``pose`` and ``t`` (the newest image's):
        points: (K, 4) the stored points (x, y, z, time last seen), world metres and simulated
            seconds, one per cell, by column and then range.
        centre: (3,) the cylinder's centre, the newest image's optical centre, world metres.
    """

    kind = "perception"

    def __init__(self, robot: RobotConfig, camera: CameraConfig, labels: LabelConfig,
                 cfg: EgocylindricalConfig) -> None:
        self.robot, self.camera, self.labels, self.cfg = robot, camera, labels, cfg
        self.depth: np.ndarray | None = None
        """(H, W) float32 the newest depth image, metres (None before the first)."""
        self.pose = (0.0, 0.0, 0.0)
        """The robot's pose (x, y, heading) when the newest image was taken, metres, radians."""
        self.t = 0.0
        """The newest image's simulated time, seconds."""
        self.pixel_rays = pixel_rays(camera)
        self.camera_geometry = np.array([camera.mount_x, camera.mount_z, camera.cx, camera.cy, camera.fx,
                                         camera.fy, camera.min_range, camera.max_range])
        self.band = np.array([robot.floor_tolerance, robot.height])
        self.tan_half = math.tan(cfg.vertical_fov / 2)
        self.owner = np.full(cfg.width * cfg.height, -1, dtype=np.int32)
        self.version = 0
        """Counts the changes of what the check sees (the stored points or the pose): a planner
        reuses its checks from the same state while it stays the same."""
        self.clear()

    def clear(self) -> None:
        """Forget every stored point (the recoveries' clear-the-maps); until the next image
        every pose is free. ``depth``, ``pose`` and ``t`` are kept."""
        self.centre = self._centre(self.pose)
        self._store(np.zeros((0, 4)))
        self.version += 1

    def _store(self, points: np.ndarray) -> None:
        """Keep of ``points`` (N, 4) the nearest of each cell of the cylinder about ``centre``
        within max_distance, and the check's view of them (memory_kernels.store_points)."""
        self.points, self.start, self.rays, colmin = store_points(
            points, self.centre, self.cfg.max_distance, self.tan_half, self.cfg.height, self.band, self.owner)
        self.table = range_table(colmin)

    def _centre(self, pose: tuple[float, float, float]) -> np.ndarray:
        """(3,) the cylinder's centre for a robot pose: the camera's optical centre, world metres."""
        x, y, heading = pose
        return np.array([x + math.cos(heading) * self.camera.mount_x, y + math.sin(heading) * self.camera.mount_x,
                         self.camera.mount_z])

    def observe(self, depth: np.ndarray, pose: tuple[float, float, float], t: float = 0.0) -> None:
        """Insert the depth image ``depth`` (H, W) float32 z-depth metres (NaN: no return) taken
        from ``pose`` (x, y, heading; world metres, radians) at simulated time ``t`` seconds, and
        move the cylinder's centre there (module docstring: forgetting, insertion, propagation)."""
        assert depth.shape == (self.camera.height, self.camera.width), depth.shape
        image = np.ascontiguousarray(depth)
        pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        rotation = np.array([pose[0], pose[1], math.cos(pose[2]), math.sin(pose[2])])
        cfg = self.cfg
        kept = keep_seen(self.points, image, self.camera_geometry, rotation, float(t), cfg.max_age,
                         cfg.clear_tolerance)
        new = image_points(image, self.pixel_rays, self.camera_geometry, rotation, self.band, cfg.max_distance,
                           float(t))
        before, seen_from = self.points[:, :3].copy(), self.pose
        self.depth, self.pose, self.t = depth, pose, float(t)
        self.centre = self._centre(pose)
        self._store(np.concatenate([new, kept]))
        now = self.points[:, :3]
        if pose != seen_from or before.shape != now.shape or not np.array_equal(before, now):
            self.version += 1

    def range_image(self) -> np.ndarray:
        """(height, width) float32 the cylinder's ranges rho, metres (NaN: empty), row 0 the top
        and column 0 the azimuth -pi (world frame)."""
        out = np.full((self.cfg.height, self.cfg.width), np.nan, dtype=np.float32)
        cells = cell_ranges(self.points, self.centre, self.cfg.width, self.cfg.height, self.tan_half)
        out[cells[:, 1].astype(int), cells[:, 0].astype(int)] = cells[:, 2]
        return out

    def _check(self, world_poses: np.ndarray, first_only: bool) -> np.ndarray:
        """(n, P) bool collisions of world poses (..., P, 3) flattened to (n, P, 3)."""
        poses = np.asarray(world_poses, dtype=np.float64)
        flat = np.ascontiguousarray(poses.reshape(-1, poses.shape[-2], 3))
        out = np.zeros(flat.shape[:2], dtype=np.bool_)
        geometry = np.array([self.centre[0], self.centre[1], checked_radius(self.robot), self.pose[0],
                             self.pose[1], self.labels.min_check_x, self.cfg.max_distance / BUCKETS])
        check_trajectories(flat, self.start, self.rays, self.table, geometry, first_only, out)
        return out

    def collides(self, world_poses: np.ndarray) -> np.ndarray:
        """(..., P) bool for world poses (..., P, 3) (x, y, heading), metres, radians."""
        poses = np.asarray(world_poses)
        return self._check(poses, False).reshape(poses.shape[:-1])

    def first_collision(self, world_poses: np.ndarray) -> np.ndarray:
        """(n,) index of each trajectory's first colliding pose (P when free) for world poses
        (n, P, 3): every candidate in one pass, each stopped at its first hit."""
        return first_collision(self._check(world_poses, True))
