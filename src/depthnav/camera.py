"""Camera geometry in one place: pixel rays, floor points into the image, angles to columns.

The depth camera sits at (mount_x, 0, mount_z) in the robot frame (x forward, y left, z up). In
its own frame (forward, left, up), pixel (row v, column u) sees along (1, -(u - cx) / fx,
-(v - cy) / fy); depth is z-depth, the distance along the optical axis. A level camera's frame is
the robot's; a tilted one's is turned by :func:`camera_rotation`: first ``roll`` about the optical
axis, then ``pitch`` about the robot's y axis (positive looks down), as ROS orients a body.
"""

from __future__ import annotations

import math

import numpy as np

from depthnav.config import CameraConfig


def camera_rotation(camera: CameraConfig) -> np.ndarray:
    """(3, 3) rotation from the camera's frame (forward, left, up) to the robot's:
    R = R_y(pitch) R_x(roll); the identity for a level camera."""
    cp, sp = math.cos(camera.pitch), math.sin(camera.pitch)
    cr, sr = math.cos(camera.roll), math.sin(camera.roll)
    pitch = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    roll = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return pitch @ roll


def ray_slopes(camera: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """(width,) leftward slopes -(u - cx) / fx of each column's rays and (height,) upward slopes
    -(v - cy) / fy of each row's: pixel (v, u) looks along (1, a[u], b[v]) in the camera's frame."""
    a = -(np.arange(camera.width, dtype=np.float64) - camera.cx) / camera.fx
    b = -(np.arange(camera.height, dtype=np.float64) - camera.cy) / camera.fy
    return a, b


def pixel_rays(camera: CameraConfig) -> np.ndarray:
    """Each pixel's ray in the robot frame, scaled so its component along the optical axis is 1.

    Returns:
        (height, width, 3) float64: R (1, -(u - cx) / fx, -(v - cy) / fy) for row v, column u,
        with R of :func:`camera_rotation` (the identity, so the forward component is 1, for a
        level camera), so a point at z-depth s along the ray is ``camera_origin + s * ray``.
    """
    a, b = ray_slopes(camera)
    rays = np.empty((camera.height, camera.width, 3))
    rays[..., 0] = 1.0
    rays[..., 1] = a[None, :]
    rays[..., 2] = b[:, None]
    if camera.level:
        return rays  # the very numbers the renderers have always used
    return rays @ camera_rotation(camera).T


def project_floor_points(points: np.ndarray, camera: CameraConfig) -> np.ndarray:
    """Image coordinates (u, v) of floor points (x, y) seen from the start pose's camera.

    Args:
        points: (..., 2) floor points, metres, robot start frame.

    Returns:
        (..., 2) float pixel coordinates (column u, row v); NaN behind the camera.
    """
    points = np.asarray(points, dtype=np.float64)
    if camera.level:
        depth = points[..., 0] - camera.mount_x
        left, up = points[..., 1], np.full(points.shape[:-1], -camera.mount_z)
    else:
        offset = np.stack([points[..., 0] - camera.mount_x, points[..., 1],
                           np.full(points.shape[:-1], -camera.mount_z)], axis=-1)
        depth, left, up = np.moveaxis(offset @ camera_rotation(camera), -1, 0)  # R^T offset
    with np.errstate(divide="ignore", invalid="ignore"):
        u = camera.cx - camera.fx * left / depth
        v = camera.cy - camera.fy * up / depth
    uv = np.stack([u, v], axis=-1)
    uv[depth <= 0] = np.nan
    return uv


def angle_columns(angles: np.ndarray, camera: CameraConfig) -> np.ndarray:
    """(A,) float image column of each heading's vanishing point (radians, left positive): where
    the floor's lines of that heading meet at the horizon (straight above them when level)."""
    angles = np.asarray(angles, dtype=np.float64)
    if camera.level:
        return camera.cx - camera.fx * np.tan(angles)
    direction = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=-1)
    forward, left, _ = np.moveaxis(direction @ camera_rotation(camera), -1, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return camera.cx - camera.fx * left / forward
