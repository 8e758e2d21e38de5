"""What a planner knows about obstacles: the current depth image only (perception space, PiPS),
or a Cartesian cost map that remembers every obstacle point the sensor has seen."""

from __future__ import annotations

import numpy as np

from depthnav.camera import pixel_rays
from depthnav.collision import PerceptionChecker, checked_radius
from depthnav.config import CameraConfig, GenerateConfig, LabelConfig, RobotConfig
from depthnav.config.planner import CostmapConfig
from depthnav.labels import first_collision
from depthnav.navigate.geometry import to_local, to_world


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
                 costmap: CostmapConfig) -> None:
        """``bounds``: (x_min, x_max, y_min, y_max) of the world's floor, metres; the map reaches
        1 m beyond it on every side."""
        self.robot, self.camera = robot, camera
        self.res = costmap.resolution
        self.obstacle_range = costmap.obstacle_range
        self.min_height = max(robot.floor_tolerance, costmap.min_height)
        x_min, x_max, y_min, y_max = bounds
        self.x0, self.y0 = x_min - 1.0, y_min - 1.0
        self.nx = int(np.ceil((x_max - x_min + 2.0) / self.res))
        self.ny = int(np.ceil((y_max - y_min + 2.0) / self.res))
        self.occupied = np.zeros((self.nx, self.ny), bool)
        self.inflated = np.zeros((self.nx, self.ny), bool)
        self.rays = pixel_rays(camera)
        r = int(np.ceil(checked_radius(robot) / self.res))
        ox, oy = np.mgrid[-r:r + 1, -r:r + 1]
        keep = (ox * ox + oy * oy) * self.res ** 2 <= (checked_radius(robot) + self.res / 2) ** 2
        self.offsets = np.stack([ox[keep], oy[keep]], axis=1)

    def observe(self, depth: np.ndarray, pose: tuple[float, float, float]) -> None:
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(depth) & (depth <= self.obstacle_range)
        s = depth[valid].astype(np.float64)
        rays = self.rays[valid]
        z = self.camera.mount_z + s * rays[:, 2]
        band = (z >= self.min_height) & (z <= self.robot.height)
        local = np.zeros((int(band.sum()), 3))
        local[:, 0] = self.camera.mount_x + s[band] * rays[band, 0]
        local[:, 1] = s[band] * rays[band, 1]
        world = to_world(local, pose)
        ix = np.floor((world[:, 0] - self.x0) / self.res).astype(int)
        iy = np.floor((world[:, 1] - self.y0) / self.res).astype(int)
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        new = np.zeros_like(self.occupied)
        new[ix[inside], iy[inside]] = True
        new &= ~self.occupied
        self.occupied |= new
        cx, cy = np.nonzero(new)
        for dx, dy in self.offsets:
            px, py = cx + dx, cy + dy
            ok = (px >= 0) & (px < self.nx) & (py >= 0) & (py < self.ny)
            self.inflated[px[ok], py[ok]] = True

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


KNOWLEDGE = ("perception", "costmap")


def make_knowledge(kind: str, embodiment: GenerateConfig, bounds: tuple[float, float, float, float],
                   costmap: CostmapConfig) -> PerceptionKnowledge | CostMapKnowledge:
    """``perception`` (PiPS on the latest image) or ``costmap`` knowledge (over ``bounds``, the
    world's floor) for the embodiment's robot and camera."""
    if kind == "perception":
        return PerceptionKnowledge(embodiment.robot, embodiment.camera, embodiment.labels)
    return CostMapKnowledge(embodiment.robot, embodiment.camera, bounds, costmap)
