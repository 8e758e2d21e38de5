"""Lens distortion of a recorded camera, as ROS's sensor_msgs/CameraInfo describes it.

A camera_info's ``D`` holds the coefficients of its ``distortion_model``. Each model here maps a
ray's ideal (pinhole) normalised image coordinates x = X / Z, y = Y / Z to the distorted ones the
raw image shows it at, which the resampler (:mod:`depthnav.deploy.frames`) turns into the source
pixel u = cx + fx xd, v = cy + fy yd (OpenCV's and image_geometry's conventions):

- ``plumb_bob`` (k1, k2, p1, p2, k3): Brown-Conrady, radial 1 + k1 r^2 + k2 r^4 + k3 r^6 and
  tangential p1, p2;
- ``rational_polynomial`` (k1, k2, p1, p2, k3, k4, k5, k6): radial
  (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4 + k6 r^6), the same tangential terms;
- ``equidistant`` (k1, k2, k3, k4): the fisheye model, theta_d = theta (1 + k1 theta^2 + ... +
  k4 theta^8) with theta = atan(r).

Missing trailing coefficients are zero. Depth is untouched: distortion moves where a ray lands
in the image, not the z-depth of what it hits.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

Distortion = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""(x, y, coefficients) -> (xd, yd), arrays of one shape, normalised image coordinates."""


def _tangential(x: np.ndarray, y: np.ndarray, r2: np.ndarray, p1: float, p2: float) -> tuple[np.ndarray, np.ndarray]:
    return 2 * p1 * x * y + p2 * (r2 + 2 * x * x), p1 * (r2 + 2 * y * y) + 2 * p2 * x * y


def _plumb_bob(x: np.ndarray, y: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k1, k2, p1, p2, k3 = d[:5]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dx, dy = _tangential(x, y, r2, p1, p2)
    return x * radial + dx, y * radial + dy


def _rational_polynomial(x: np.ndarray, y: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k1, k2, p1, p2, k3, k4, k5, k6 = d[:8]
    r2 = x * x + y * y
    with np.errstate(divide="ignore", invalid="ignore"):
        radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    dx, dy = _tangential(x, y, r2, p1, p2)
    return x * radial + dx, y * radial + dy


def _equidistant(x: np.ndarray, y: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k1, k2, k3, k4 = d[:4]
    r = np.hypot(x, y)
    theta = np.arctan(r)
    t2 = theta * theta
    theta_d = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(r > 1e-12, theta_d / r, 1.0)
    return x * scale, y * scale


MODELS: dict[str, tuple[int, Distortion]] = {"plumb_bob": (5, _plumb_bob),
                                             "rational_polynomial": (8, _rational_polynomial),
                                             "equidistant": (4, _equidistant)}
"""camera_info distortion_model -> (its coefficient count, its mapping)."""


def is_distorted(coefficients: Sequence[float]) -> bool:
    """Whether any coefficient is non-zero (an all-zero D, or none, is a pinhole camera)."""
    return any(float(c) != 0.0 for c in coefficients)


def distort(x: np.ndarray, y: np.ndarray, model: str, coefficients: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The distorted normalised coordinates of the ideal ones ``x``, ``y`` under ``model``
    (a key of :data:`MODELS`) with ``coefficients`` (ROS's D, zero-padded when short)."""
    count, mapping = MODELS[model]
    d = np.zeros(max(count, len(coefficients)))
    d[: len(coefficients)] = np.asarray(coefficients, dtype=np.float64)
    return mapping(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64), d)
