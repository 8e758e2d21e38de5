"""What a planner knows about obstacles: the current depth image only (perception space, PiPS),
or a Cartesian cost map that remembers every obstacle point the sensor has seen."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from depthnav.camera import pixel_rays
from depthnav.collision import PerceptionChecker, checked_radius
from depthnav.config import CameraConfig, GenerateConfig, LabelConfig, RobotConfig
from depthnav.config.planner import CostmapConfig
from depthnav.labels import first_collision
from depthnav.navigate.geometry import to_local


class PerceptionKnowledge:
    """PiPS checks against the latest depth image, taken at the robot's pose then."""

    kind = "perception"

    def __init__(self, robot: RobotConfig, camera: CameraConfig, labels: LabelConfig) -> None:
        self.robot, self.camera, self.labels = robot, camera, labels
        self.depth: np.ndarray | None = None
        self.pose = (0.0, 0.0, 0.0)

    def observe(self, depth: np.ndarray, pose: tuple[float, float, float]) -> None:
        self.depth, self.pose = depth, pose

    def _checker(self, world_poses: np.ndarray) -> PerceptionChecker:
        assert self.depth is not None
        return PerceptionChecker(to_local(world_poses, self.pose), self.robot, self.camera, self.labels)

    def collides(self, world_poses: np.ndarray) -> np.ndarray:
        """(..., P) bool for world poses (..., P, 3)."""
        return self._checker(world_poses).check(self.depth)

    def first_collision(self, world_poses: np.ndarray) -> np.ndarray:
        """(n,) index of each trajectory's first colliding pose (P when free) for world poses
        (n, P, 3): every candidate in one pass, each stopped at its first hit."""
        return self._checker(world_poses).first_collisions(self.depth)


class CostMapKnowledge:
    """An occupancy grid over the world: obstacle points (inside the robot's height band, from
    planner.costmap.min_height up, within planner.costmap.obstacle_range) seen in any depth image
    so far, inflated by the checked radius. Nothing is ever cleared."""

    kind = "costmap"

    def __init__(self, robot: RobotConfig, camera: CameraConfig, bounds: tuple[float, float, float, float],
                 costmap: CostmapConfig, margin: float = 1.0) -> None:
        """``bounds``: (x_min, x_max, y_min, y_max) of the world's floor, metres; the map reaches
        ``margin`` metres beyond it on every side (0: cell (0, 0) starts at (x_min, y_min), as the
        global planner's grid)."""
        self.robot, self.camera = robot, camera
        self.res = costmap.resolution
        self.obstacle_range = costmap.obstacle_range
        self.min_height = max(robot.floor_tolerance, costmap.min_height)
        x_min, x_max, y_min, y_max = bounds
        self.x0, self.y0 = x_min - margin, y_min - margin
        self.nx = max(1, math.ceil((x_max - x_min + 2.0 * margin) / self.res - 1e-9))
        self.ny = max(1, math.ceil((y_max - y_min + 2.0 * margin) / self.res - 1e-9))
        self.occupied = np.zeros((self.nx, self.ny), bool)
        self.inflated = np.zeros((self.nx, self.ny), bool)
        self.rays = pixel_rays(camera)
        r = int(np.ceil(checked_radius(robot) / self.res))
        ox, oy = np.mgrid[-r:r + 1, -r:r + 1]
        keep = (ox * ox + oy * oy) * self.res ** 2 <= (checked_radius(robot) + self.res / 2) ** 2
        self.offsets = np.ascontiguousarray(np.stack([ox[keep], oy[keep]], axis=1), dtype=np.int64)

    def observe(self, depth: np.ndarray, pose: tuple[float, float, float]) -> None:
        """Mark the cells of the obstacle points in ``depth`` (H, W) metres, seen from ``pose``
        (x, y, heading), and inflate every newly marked cell by the checked radius."""
        image = np.ascontiguousarray(depth)
        cos_th, sin_th = float(np.cos(pose[2])), float(np.sin(pose[2]))  # numpy's, as to_world takes them
        # NumPy compares a float32 image with a Python float in float32: so does the kernel
        limit = image.dtype.type(self.obstacle_range)
        _mark(image, self.rays, limit, self.camera.mount_x, self.camera.mount_z, self.min_height,
              self.robot.height, float(pose[0]), float(pose[1]), cos_th, sin_th, self.x0, self.y0, self.res,
              self.occupied, self.inflated, self.offsets)

    def collides(self, world_poses: np.ndarray) -> np.ndarray:
        ix = np.floor((world_poses[..., 0] - self.x0) / self.res).astype(int)
        iy = np.floor((world_poses[..., 1] - self.y0) / self.res).astype(int)
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        out = np.zeros(world_poses.shape[:-1], bool)
        out[inside] = self.inflated[ix[inside], iy[inside]]
        return out

    def first_collision(self, world_poses: np.ndarray) -> np.ndarray:
        """(n,) index of each trajectory's first pose in an inflated cell (P when free) for
        world poses (n, P, 3), every candidate in one vectorised lookup."""
        return first_collision(self.collides(world_poses))


@njit(cache=True, nogil=True)
def _mark(depth: np.ndarray, rays: np.ndarray, limit: float, mount_x: float, mount_z: float, bottom: float,
          top: float, px: float, py: float, c: float, s: float, x0: float, y0: float, res: float,
          occupied: np.ndarray, inflated: np.ndarray, offsets: np.ndarray) -> None:  # pragma: no cover
    """The cost map's marking, pixel by pixel: a return within ``limit`` metres whose point lies
    between ``bottom`` and ``top`` metres up marks its cell of ``occupied`` (nx, ny) and, when the
    cell is new, every cell at ``offsets`` (k, 2) around it in ``inflated``. The point's
    arithmetic is numpy's for the same point, term for term: camera ``(mount_x, 0, mount_z) + s
    ray`` in the robot frame, then the robot's pose (px, py) with heading cosine ``c`` and sine ``s``."""
    nx, ny = occupied.shape
    for v in range(depth.shape[0]):
        for u in range(depth.shape[1]):
            d = depth[v, u]
            if not (math.isfinite(d) and d <= limit):
                continue
            dist = np.float64(d)
            z = mount_z + dist * rays[v, u, 2]
            if not (z >= bottom and z <= top):
                continue
            lx, ly = mount_x + dist * rays[v, u, 0], dist * rays[v, u, 1]
            ix = math.floor(((px + c * lx - s * ly) - x0) / res)
            iy = math.floor(((py + s * lx + c * ly) - y0) / res)
            if ix < 0 or ix >= nx or iy < 0 or iy >= ny or occupied[ix, iy]:
                continue
            occupied[ix, iy] = True
            for k in range(offsets.shape[0]):
                qx, qy = ix + offsets[k, 0], iy + offsets[k, 1]
                if 0 <= qx < nx and 0 <= qy < ny:
                    inflated[qx, qy] = True


KNOWLEDGE = ("perception", "costmap")


def make_knowledge(kind: str, embodiment: GenerateConfig, bounds: tuple[float, float, float, float],
                   costmap: CostmapConfig) -> PerceptionKnowledge | CostMapKnowledge:
    """``perception`` (PiPS on the latest image) or ``costmap`` knowledge (over ``bounds``, the
    world's floor) for the embodiment's robot and camera."""
    if kind == "perception":
        return PerceptionKnowledge(embodiment.robot, embodiment.camera, embodiment.labels)
    return CostMapKnowledge(embodiment.robot, embodiment.camera, bounds, costmap)
