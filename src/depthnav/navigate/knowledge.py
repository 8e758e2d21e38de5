"""What a planner knows about obstacles: the current depth image only (perception space, PiPS),
or a Cartesian cost map that remembers the obstacle points the sensor has seen (all of them, or
with a clearing range until a later ray passes through where they were)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from depthnav.camera import pixel_rays
from depthnav.collision import PerceptionChecker, checked_radius
from depthnav.config import CameraConfig, GenerateConfig, LabelConfig, RobotConfig
from depthnav.config.planner import CostmapConfig, EgocylindricalConfig
from depthnav.labels import first_collision
from depthnav.navigate.costmap_kernels import (HEIGHT_BINS, clear_image, locate, mark_cells, point_cell, settle,
                                              tube_caps)
from depthnav.navigate.geometry import to_local
from depthnav.navigate.memory import EgocylindricalKnowledge


class PerceptionKnowledge:
    """PiPS checks against the latest depth image, taken at the robot's pose then."""

    kind = "perception"

    def __init__(self, robot: RobotConfig, camera: CameraConfig, labels: LabelConfig) -> None:
        self.robot, self.camera, self.labels = robot, camera, labels
        self.depth: np.ndarray | None = None
        self.pose = (0.0, 0.0, 0.0)

    def observe(self, depth: np.ndarray, pose: tuple[float, float, float], t: float = 0.0) -> None:
        """Keep ``depth`` (H, W) metres, seen from ``pose`` (x, y, heading); ``t`` (simulated
        seconds) is not used."""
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
    planner.costmap.min_height up, within planner.costmap.obstacle_range) seen in the depth
    images so far, inflated by the checked radius.

    With planner.costmap.clearing_range 0 nothing is ever cleared. Above 0, each image first
    clears what its rays pass through, up to that range, then marks what it sees: each cell
    keeps height bins, and a ray clears only the bins it crosses there, so a ray under a table
    top or over a low box leaves it marked (:mod:`depthnav.navigate.costmap_kernels` has the
    rules). ``occupied`` and ``inflated`` (nx, ny) bool are right after every :meth:`observe`
    (``inflated``: an occupied cell within the checked radius)."""

    kind = "costmap"

    def __init__(self, robot: RobotConfig, camera: CameraConfig, bounds: tuple[float, float, float, float],
                 costmap: CostmapConfig, margin: float = 1.0, height_bins: int = HEIGHT_BINS) -> None:
        """``bounds``: (x_min, x_max, y_min, y_max) of the world's floor, metres; the map reaches
        ``margin`` metres beyond it on every side (0: cell (0, 0) starts at (x_min, y_min), as the
        global planner's grid). ``height_bins`` (1 to 32) split the marking band for clearing; 1
        makes the clearing 2-D (a ray through a cell clears it at any height of the band)."""
        assert 1 <= height_bins <= 32, height_bins
        self.robot, self.camera = robot, camera
        self.res = costmap.resolution
        self.obstacle_range = costmap.obstacle_range
        self.clearing_range = costmap.clearing_range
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
        self.bins = height_bins
        self.bin_height = max(robot.height - self.min_height, 1e-9) / height_bins
        """Height of one bin, metres (the band from ``min_height`` to the robot's height)."""
        self.voxels: np.ndarray | None = None
        """(nx, ny) uint32 height bins of each cell (bit k: bin k); None without clearing."""
        self.counts = np.zeros((0, 0), np.int32)
        """(nx, ny) occupied cells within the checked radius of each cell (with clearing)."""
        if self.clearing_range > 0:
            self._clearing_buffers()

    def _clearing_buffers(self) -> None:
        """The per-cell and per-pixel arrays of the clearing kernels."""
        h, w = self.camera.height, self.camera.width
        self.voxels = np.zeros((self.nx, self.ny), np.uint32)
        self.counts = np.zeros((self.nx, self.ny), np.int32)
        self.norms = np.ascontiguousarray(np.linalg.norm(self.rays, axis=2))
        self.emptied = np.empty(self.nx * self.ny, np.int64)
        self.stamps = np.zeros((self.nx, self.ny), np.int64)
        self.looks = 0
        self.cells = np.empty((h, w), np.int64)
        self.bits = np.empty((h, w), np.uint32)
        self.row_caps = np.empty((h, w))
        self.caps = np.empty((h, w))

    def observe(self, depth: np.ndarray, pose: tuple[float, float, float], t: float = 0.0) -> None:
        """With a clearing range, clear along the rays of ``depth`` (H, W) metres seen from
        ``pose`` (x, y, heading); then mark the cells of its obstacle points and inflate every
        newly marked cell by the checked radius. ``t`` (simulated seconds) is not used."""
        del t
        image = np.ascontiguousarray(depth)
        cos_th, sin_th = float(np.cos(pose[2])), float(np.sin(pose[2]))  # numpy's, as to_world takes them
        # NumPy compares a float32 image with a Python float in float32: so does the kernel
        limit = image.dtype.type(self.obstacle_range)
        cam, px, py = self.camera, float(pose[0]), float(pose[1])
        if self.voxels is None:
            _mark(image, self.rays, limit, cam.mount_x, cam.mount_z, self.min_height, self.robot.height, px, py,
                  cos_th, sin_th, self.x0, self.y0, self.res, self.occupied, self.inflated, self.offsets)
            return
        geometry = (self.min_height, self.robot.height, self.bin_height, self.bins, px, py, cos_th, sin_th,
                    self.x0, self.y0, self.res)
        self.looks += 1
        locate(image, self.rays, limit, cam.mount_x, cam.mount_z, *geometry, self.cells, self.bits, self.stamps,
               self.looks)
        tube_caps(image, self.cells, cam.fx, cam.fy, self.res, self.row_caps, self.caps)
        n = clear_image(image, self.rays, self.norms, self.clearing_range, cam.fx, cam.mount_x, cam.mount_z,
                        cam.min_range, *geometry, self.voxels, self.stamps, self.looks, self.caps, self.emptied)
        mark_cells(self.cells, self.bits, self.voxels, self.occupied, self.counts, self.inflated, self.offsets)
        settle(self.emptied, n, self.voxels, self.occupied, self.counts, self.inflated, self.offsets)

    def clear(self) -> None:
        """Forget every mark (Nav2's clear-the-local-costmap recovery); the arrays stay the same
        objects."""
        self.occupied.fill(False)
        self.inflated.fill(False)
        self.counts.fill(0)
        if self.voxels is not None:
            self.voxels.fill(0)

    def collides(self, world_poses: np.ndarray) -> np.ndarray:
        """(..., P) bool: whether each world pose (..., P, 3) stands in an inflated cell (outside
        the map: free)."""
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
    cell is new, every cell at ``offsets`` (k, 2) around it in ``inflated``; the point's cell
    is :func:`depthnav.navigate.costmap_kernels.point_cell`'s (numpy's arithmetic, term for term)."""
    nx, ny = occupied.shape
    for v in range(depth.shape[0]):
        for u in range(depth.shape[1]):
            ix, iy, _ = point_cell(depth[v, u], rays[v, u], limit, mount_x, mount_z, bottom, top, px, py, c, s, x0,
                                   y0, res, nx, ny)
            if ix < 0 or occupied[ix, iy]:
                continue
            occupied[ix, iy] = True
            for k in range(offsets.shape[0]):
                qx, qy = ix + offsets[k, 0], iy + offsets[k, 1]
                if 0 <= qx < nx and 0 <= qy < ny:
                    inflated[qx, qy] = True


KNOWLEDGE = ("perception", "costmap")


def make_knowledge(kind: str, embodiment: GenerateConfig, bounds: tuple[float, float, float, float],
                   costmap: CostmapConfig, memory: EgocylindricalConfig | None = None
                   ) -> PerceptionKnowledge | CostMapKnowledge | EgocylindricalKnowledge:
    """``perception`` (PiPS on the latest image, or with ``memory`` on the egocylindrical
    memory of every image so far) or ``costmap`` knowledge (over ``bounds``, the world's floor)
    for the embodiment's robot and camera."""
    if kind == "perception" and memory is not None:
        return EgocylindricalKnowledge(embodiment.robot, embodiment.camera, embodiment.labels, memory)
    if kind == "perception":
        return PerceptionKnowledge(embodiment.robot, embodiment.camera, embodiment.labels)
    return CostMapKnowledge(embodiment.robot, embodiment.camera, bounds, costmap)
