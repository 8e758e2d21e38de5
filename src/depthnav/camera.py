"""Camera geometry in one place: pixel rays, floor points into the image, angles to columns.

The depth camera sits at (mount_x, 0, mount_z) in the robot frame (x forward, y left, z up) and
looks along +x. Pixel (row v, column u) sees along (1, -(u - cx) / fx, -(v - cy) / fy); depth is
z-depth, the distance along the optical axis.
"""

from __future__ import annotations

import numpy as np

from depthnav.config import CameraConfig


def ray_slopes(camera: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """(width,) leftward slopes -(u - cx) / fx of each column's rays and (height,) upward slopes
    -(v - cy) / fy of each row's: pixel (v, u) looks along (1, a[u], b[v])."""
    a = -(np.arange(camera.width, dtype=np.float64) - camera.cx) / camera.fx
    b = -(np.arange(camera.height, dtype=np.float64) - camera.cy) / camera.fy
    return a, b


def pixel_rays(camera: CameraConfig) -> np.ndarray:
    """Each pixel's ray in the robot frame, scaled so its forward (x) component is 1.

    Returns:
        (height, width, 3) float64: (1, -(u - cx) / fx, -(v - cy) / fy) for row v, column u, so a
        point at z-depth s along the ray is ``camera_origin + s * ray``.
    """
    a, b = ray_slopes(camera)
    rays = np.empty((camera.height, camera.width, 3))
    rays[..., 0] = 1.0
    rays[..., 1] = a[None, :]
    rays[..., 2] = b[:, None]
    return rays


def project_floor_points(points: np.ndarray, camera: CameraConfig) -> np.ndarray:
    """Image coordinates (u, v) of floor points (x, y) seen from the start pose's camera.

    Args:
        points: (..., 2) floor points, metres, robot start frame.

    Returns:
        (..., 2) float pixel coordinates (column u, row v); NaN behind the camera.
    """
    depth = points[..., 0] - camera.mount_x
    with np.errstate(divide="ignore", invalid="ignore"):
        u = camera.cx - camera.fx * points[..., 1] / depth
        v = camera.cy + camera.fy * camera.mount_z / depth
    uv = np.stack([u, v], axis=-1)
    uv[depth <= 0] = np.nan
    return uv


def angle_columns(angles: np.ndarray, camera: CameraConfig) -> np.ndarray:
    """(A,) float image column that a heading of each angle (radians, left positive) points at."""
    return camera.cx - camera.fx * np.tan(np.asarray(angles, dtype=np.float64))
