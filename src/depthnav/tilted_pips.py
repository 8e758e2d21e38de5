"""PiPS checks for any camera mount: tilted (pitch, roll) or outside the robot's height band.

The rule is the level check's (:class:`depthnav.collision.PerceptionChecker`), pixel by pixel:
the ray of pixel (v, u), ``origin + t * ray`` with t the z-depth (:func:`depthnav.camera.pixel_rays`),
meets the checked solid of a pose (the vertical cylinder of the checked radius from
floor_tolerance to height, at the pose's centre) over an interval [t_in, t_out] of t >= 0; the
pose collides when some pixel's observed depth d satisfies t_in < t_out and d < t_out (as
float32): an observed surface lies inside the solid or hides part of it. NaN pixels and the
parts of the solid outside the image are free; poses with x <= min_check_x are not checked.

A tilted camera's rays of one column no longer share a horizontal direction, so the level
check's column-wise prefix minimum does not apply. Instead, per image, only the pixels that can
collide at all are kept: d below the ray's exit from the height band (a floor return never is),
and their minimum per block of BLOCK x BLOCK pixels. Per pose, the image box of the solid (its
bounding box's corners projected) is visited block by block; a block whose minimum depth is not
below the largest z-depth any point of the solid has is skipped, and the pixels of the others
are tested exactly. The pruning skips only tests that cannot pass: it changes the cost, never
an answer.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from depthnav.camera import camera_rotation, pixel_rays
from depthnav.config import CameraConfig, RobotConfig

BLOCK = 8
"""Side of the pixel blocks whose minimum depth prunes the exact tests, pixels."""


class TiltedPips:
    """The PiPS check of trajectories (n, P, 3) against depth images of any camera mount."""

    def __init__(self, radius: float, robot: RobotConfig, camera: CameraConfig, min_check_x: float) -> None:
        """Args:
            radius: the checked solid's radius (robot radius + safety expansion), metres.
        """
        self.rays = np.ascontiguousarray(pixel_rays(camera))
        rot = camera_rotation(camera)
        self.geometry = np.array([camera.mount_x, 0.0, camera.mount_z, radius, robot.floor_tolerance,
                                  robot.height, min_check_x, camera.fx, camera.fy, camera.cx, camera.cy])
        self.to_camera = np.ascontiguousarray(rot.T)
        self.exit = band_exit(self.rays, camera.mount_z, robot.floor_tolerance, robot.height).astype(np.float32)
        self.height, self.width = camera.height, camera.width

    def candidates(self, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((H, W) float32 depth where it can collide, else infinity; (H/B, W/B) block minima)."""
        d = np.asarray(depth, dtype=np.float32)
        with np.errstate(invalid="ignore"):
            cand = np.where(d < self.exit, d, np.float32(np.inf)).astype(np.float32)
        bh, bw = -(-self.height // BLOCK), -(-self.width // BLOCK)
        padded = np.full((bh * BLOCK, bw * BLOCK), np.inf, dtype=np.float32)
        padded[: self.height, : self.width] = cand
        blocks = padded.reshape(bh, BLOCK, bw, BLOCK).min(axis=(1, 3))
        return cand, np.ascontiguousarray(blocks)

    def check(self, trajectories: np.ndarray, depth: np.ndarray, first_only: bool) -> np.ndarray:
        """(n, P) bool: which poses of ``trajectories`` (n, P, 3) collide with the image."""
        cand, blocks = self.candidates(depth)
        out = np.zeros(trajectories.shape[:2], dtype=np.bool_)
        _tilted(trajectories, cand, blocks, self.rays, self.to_camera, self.geometry, first_only, out)
        return out


def band_exit(rays: np.ndarray, mount_z: float, bottom: float, top: float) -> np.ndarray:
    """(H, W) the z-depth at which each pixel's ray leaves the height band [bottom, top] for
    good (infinity for a horizontal ray inside it, -infinity when it never reaches the band)."""
    rz = rays[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        up, down = (top - mount_z) / rz, (bottom - mount_z) / rz
    flat = np.where(bottom <= mount_z <= top, np.inf, -np.inf)
    return np.where(rz > 0, up, np.where(rz < 0, down, flat))


@njit(cache=True, nogil=True, inline="always")
def _interval(o: np.ndarray, r: np.ndarray, px: float, py: float, radius: float, bottom: float,
              top: float) -> tuple[float, float]:  # pragma: no cover
    """[t_in, t_out] of the ray o + t r (t >= 0) inside the cylinder at (px, py); t_out <= t_in
    when it misses."""
    dx, dy = o[0] - px, o[1] - py
    qa = r[0] * r[0] + r[1] * r[1]
    qc = dx * dx + dy * dy - radius * radius
    if qa < 1e-300:
        if qc >= 0.0:
            return 0.0, -1.0
        s_near, s_far = -math.inf, math.inf
    else:
        qb = dx * r[0] + dy * r[1]
        disc = qb * qb - qa * qc
        if disc < 0.0:
            return 0.0, -1.0
        root = math.sqrt(disc)
        s_near, s_far = (-qb - root) / qa, (-qb + root) / qa
    if r[2] > 0.0:
        b_lo, b_hi = (bottom - o[2]) / r[2], (top - o[2]) / r[2]
    elif r[2] < 0.0:
        b_lo, b_hi = (top - o[2]) / r[2], (bottom - o[2]) / r[2]
    elif bottom <= o[2] <= top:
        b_lo, b_hi = -math.inf, math.inf
    else:
        return 0.0, -1.0
    return max(s_near, b_lo, 0.0), min(s_far, b_hi)


@njit(cache=True, nogil=True, inline="always")
def _image_box(px: float, py: float, to_camera: np.ndarray, g: np.ndarray, height: int,
               width: int) -> tuple[int, int, int, int, float]:  # pragma: no cover
    """(v0, v1, u0, u1, far): the pixel box holding the solid's image (the whole image when part
    of its bounding box is behind the camera) and the largest z-depth of its bounding box."""
    radius, bottom, top = g[3], g[4], g[5]
    fx, fy, cx, cy = g[7], g[8], g[9], g[10]
    u_min, u_max, v_min, v_max, far = math.inf, -math.inf, math.inf, -math.inf, -math.inf
    behind = False
    for corner in range(8):
        x = px + (radius if corner & 1 else -radius) - g[0]
        y = py + (radius if corner & 2 else -radius) - g[1]
        z = (top if corner & 4 else bottom) - g[2]
        f = to_camera[0, 0] * x + to_camera[0, 1] * y + to_camera[0, 2] * z
        left = to_camera[1, 0] * x + to_camera[1, 1] * y + to_camera[1, 2] * z
        up = to_camera[2, 0] * x + to_camera[2, 1] * y + to_camera[2, 2] * z
        far = max(far, f)
        if f <= 1e-9:
            behind = True
            continue
        u, v = cx - fx * left / f, cy - fy * up / f
        u_min, u_max, v_min, v_max = min(u_min, u), max(u_max, u), min(v_min, v), max(v_max, v)
    far += 1e-6 * abs(far) + 1e-6  # above any rounding of a t_out inside the box
    if behind:
        return 0, height - 1, 0, width - 1, far
    v0, v1 = max(0, int(math.floor(v_min)) - 1), min(height - 1, int(math.ceil(v_max)) + 1)
    u0, u1 = max(0, int(math.floor(u_min)) - 1), min(width - 1, int(math.ceil(u_max)) + 1)
    return v0, v1, u0, u1, far


@njit(cache=True, nogil=True)
def _pose_collides(px: float, py: float, cand: np.ndarray, blocks: np.ndarray, rays: np.ndarray,
                   to_camera: np.ndarray, g: np.ndarray) -> bool:  # pragma: no cover
    """Whether the solid at (px, py) meets a candidate pixel's hidden space (module docstring)."""
    height, width = cand.shape
    v0, v1, u0, u1, far = _image_box(px, py, to_camera, g, height, width)
    if v1 < v0 or u1 < u0:
        return False
    o = g[0:3]
    for bv in range(v0 // BLOCK, v1 // BLOCK + 1):
        for bu in range(u0 // BLOCK, u1 // BLOCK + 1):
            if not blocks[bv, bu] < far:
                continue
            for v in range(max(v0, bv * BLOCK), min(v1, bv * BLOCK + BLOCK - 1) + 1):
                for u in range(max(u0, bu * BLOCK), min(u1, bu * BLOCK + BLOCK - 1) + 1):
                    d = cand[v, u]
                    if not d < far:
                        continue
                    t_in, t_out = _interval(o, rays[v, u], px, py, g[3], g[4], g[5])
                    if t_out > t_in and d < np.float32(t_out):
                        return True
    return False


@njit(cache=True, nogil=True)
def _tilted(trajectories: np.ndarray, cand: np.ndarray, blocks: np.ndarray, rays: np.ndarray,
            to_camera: np.ndarray, g: np.ndarray, first_only: bool, out: np.ndarray) -> None:  # pragma: no cover
    """Mark ``out`` (n, P) where pose (n, P, 3) collides; ``g`` holds (origin x, y, z, radius,
    bottom, top, min_check_x, fx, fy, cx, cy)."""
    for i in range(trajectories.shape[0]):
        for j in range(trajectories.shape[1]):
            x, y = trajectories[i, j, 0], trajectories[i, j, 1]
            if x > g[6] and _pose_collides(x, y, cand, blocks, rays, to_camera, g):
                out[i, j] = True
                if first_only:
                    break
