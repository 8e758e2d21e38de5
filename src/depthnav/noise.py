"""Depth-sensor noise for Kinect-class structured-light cameras: numpy, seeded, torch-free.

:func:`apply_noise` turns clean z-depth images (metres, NaN = no return) into what such a sensor
would report, term by term (each scaled or switched off by :class:`depthnav.config.noise.NoiseConfig`):

1. Lateral noise: each pixel reads the depth of a neighbour displaced by N(0, sigma_L) pixels in
   each direction (rounded), sigma_L = lateral * (lateral_base + lateral_angle * theta /
   (pi/2 - theta)) (Nguyen, Izadi and Lovell 2012: 0.8 + 0.035 theta / (pi/2 - theta) px at
   640x480, over 4 for 140x120).
2. Axial noise: z + N(0, sigma_z), sigma_z = axial * (axial_base + axial_quadratic (z -
   axial_offset)^2 + axial_angle / sqrt(z) * theta^2 / (pi/2 - theta)^2) metres (Nguyen et al.
   2012: 0.0012 + 0.0019 (z - 0.4)^2, plus 0.0001 / sqrt(z) theta^2 / (pi/2 - theta)^2).
   theta is the incidence angle between the pixel's ray and the surface normal, both from the
   clean image itself (normals from the cross product of neighbouring back-projected points),
   capped at max_incidence.
3. Disparity quantisation: z = b f / d with baseline b, the image's focal length f = fx and the
   disparity d rounded to steps of disparity_step * width / native_width pixels (Kinect v1: 1/8
   px at 640x480, so depth resolution grows with z^2: about 4 cm at 4 m).
4. The projector's shadow: beside every depth edge (a step of more than edge_jump between
   horizontal neighbours) the background on ``shadow_side`` gets no return over shadow * b f
   (1/z_near - 1/z_far) pixels, the disparity difference of the two surfaces.
5. Flying pixels: each edge pixel (a 4-neighbour differs by more than edge_jump) reads, with
   probability flying_rate, a uniform mix of its own depth and that neighbour's.
6. Holes: square patches of side 2 hole_radius + 1 around pixel centres drawn with probability
   hole_rate read no return.
7. The sensor's range: returns outside [min_range, max_range] read no return, as before.

Every random draw comes from the generator given per image, in a fixed order (raster order,
then the holes), so the same seed gives the same noisy image whatever else is in the batch. The
per-pixel work runs in compiled (numba) passes: about 0.8 ms per 140x120 image with ``kinect``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from depthnav import rng
from depthnav.camera import ray_slopes
from depthnav.config import CameraConfig
from depthnav.config.noise import NoiseConfig


def incidence_angles(depth: np.ndarray, camera: CameraConfig) -> np.ndarray:
    """(H, W) angle between each pixel's ray and the surface normal, radians (0 facing the camera).

    Normals are the cross product of the back-projected points' central differences along the
    row and the column (one-sided where a neighbour is missing); pixels with no normal read 0.
    """
    out = np.zeros(depth.shape, dtype=np.float64)
    _incidence(np.asarray(depth, dtype=np.float64), *ray_slopes(camera), out)
    return out


def apply_noise(depth: np.ndarray, cfg: NoiseConfig, camera: CameraConfig,
                rng: np.random.Generator) -> np.ndarray:
    """One noisy copy of the clean z-depth image ``depth`` (H, W), metres, NaN = no return.

    Returns:
        (H, W) float32 z-depth, metres, NaN = no return; ``depth`` itself is left unchanged. With
        every term off the result equals the input.
    """
    clean = np.ascontiguousarray(depth, dtype=np.float64)
    if not cfg.active:
        return clean.astype(np.float32)
    h, w = clean.shape
    theta = incidence_angles(clean, camera)
    params = np.array([cfg.lateral, cfg.lateral_base, cfg.lateral_angle, cfg.axial, cfg.axial_base,
                       cfg.axial_quadratic, cfg.axial_offset, cfg.axial_angle, cfg.max_incidence,
                       cfg.baseline * camera.fx, cfg.disparity_step * camera.width / cfg.native_width,
                       cfg.shadow, 1.0 if cfg.shadow_side == "left" else 0.0, cfg.edge_jump, cfg.flying_rate,
                       camera.min_range, camera.max_range])
    out = np.empty((h, w))
    _sensor(clean, theta, params, rng, out)
    if cfg.hole_rate > 0:  # about hole_rate x pixels holes, centred anywhere
        centres = rng.integers(0, h * w, rng.binomial(h * w, cfg.hole_rate))
        r = cfg.hole_radius
        for c in centres.tolist():
            v, u = divmod(c, w)
            out[max(v - r, 0):v + r + 1, max(u - r, 0):u + r + 1] = np.nan
    return out.astype(np.float32)


@dataclass
class SensorNoise:
    """A noise setting bound to a camera, a named random stream (:mod:`depthnav.rng`) and a seed:
    what training, evaluation, navigation and generation hand around. Each image's generator is
    the stream's at the image's key (e.g. (epoch, sample) for ``train/augment``)."""

    cfg: NoiseConfig
    camera: CameraConfig
    stream: str
    seed: int = 0

    def image(self, depth: np.ndarray, *key: int) -> np.ndarray:
        """(H, W) float32 noisy copy of ``depth`` (H, W) for ``key``."""
        return apply_noise(depth, self.cfg, self.camera, rng.generator(self.stream, self.seed, *key))

    def batch(self, depth: np.ndarray, keys: list[tuple[int, ...]]) -> np.ndarray:
        """(N, H, W) float32 noisy copies of ``depth`` (N, H, W), image i keyed by ``keys[i]``."""
        out = np.empty(np.shape(depth), dtype=np.float32)
        for i, (image, key) in enumerate(zip(depth, keys)):
            out[i] = self.image(image, *key)
        return out


class NoisyRenderer:
    """A renderer whose every image passes through ``noise``: image n is keyed by (*``key``, n)."""

    def __init__(self, renderer: Any, noise: SensorNoise, *key: int) -> None:
        self.renderer, self.noise, self.key, self.count = renderer, noise, key, 0

    def render(self, *args: Any, **kwargs: Any) -> np.ndarray:
        depth = self.renderer.render(*args, **kwargs)
        self.count += 1
        return self.noise.image(depth, *self.key, self.count)


@njit(cache=True, nogil=True, inline="always")
def _point_difference(z: np.ndarray, v: int, u: int, dv: int, du: int, a: np.ndarray,
                      b: np.ndarray) -> tuple[float, float, float]:  # pragma: no cover
    """The back-projected points' difference at (v, u) along (dv, du): central, else one-sided,
    else NaN."""
    h, w = z.shape
    v0, u0, v1, u1 = v - dv, u - du, v + dv, u + du
    ahead = v1 < h and u1 < w and math.isfinite(z[v1, u1])
    behind = v0 >= 0 and u0 >= 0 and math.isfinite(z[v0, u0])
    if ahead and behind:
        scale = 0.5
    elif ahead:
        v0, u0, scale = v, u, 1.0
    elif behind:
        v1, u1, scale = v, u, 1.0
    else:
        return math.nan, math.nan, math.nan
    p1, p0 = z[v1, u1], z[v0, u0]
    return (scale * (p1 - p0), scale * (p1 * a[u1] - p0 * a[u0]), scale * (p1 * b[v1] - p0 * b[v0]))


@njit(cache=True, nogil=True)
def _incidence(z: np.ndarray, a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """Fill ``out`` (H, W) with incidence angles of the image ``z`` (see :func:`incidence_angles`)."""
    h, w = z.shape
    for v in range(h):
        for u in range(w):
            if not math.isfinite(z[v, u]):
                continue
            x1, y1, z1 = _point_difference(z, v, u, 0, 1, a, b)
            x2, y2, z2 = _point_difference(z, v, u, 1, 0, a, b)
            nx, ny, nz = y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2
            norm = math.sqrt(nx * nx + ny * ny + nz * nz) * math.sqrt(1.0 + a[u] * a[u] + b[v] * b[v])
            if norm > 0.0 and math.isfinite(norm):
                out[v, u] = math.acos(min(abs(nx + ny * a[u] + nz * b[v]) / norm, 1.0))


@njit(cache=True, nogil=True)
def _sensor(clean: np.ndarray, theta: np.ndarray, p: np.ndarray, rng: np.random.Generator,
            out: np.ndarray) -> None:  # pragma: no cover
    """Terms 1-5 and 7 of the module docstring into ``out`` (H, W); ``p`` holds (lateral,
    lateral_base, lateral_angle, axial, axial_base, axial_quadratic, axial_offset, axial_angle,
    max_incidence, b f, disparity step px, shadow, shadow on the left, edge_jump, flying_rate,
    min_range, max_range)."""
    h, w = clean.shape
    lateral, lat_base, lat_angle, axial = p[0], p[1], p[2], p[3]
    ax_base, ax_quad, ax_offset, ax_angle, max_inc, bf, step = p[4], p[5], p[6], p[7], p[8], p[9], p[10]
    shadow, left, jump, flying, near_limit, far_limit = p[11], p[12] > 0.5, p[13], p[14], p[15], p[16]
    for v in range(h):  # 1-3: lateral, axial, quantisation
        for u in range(w):
            sv, su = v, u
            if lateral > 0.0:
                th = min(theta[v, u], max_inc)
                sigma = lateral * (lat_base + lat_angle * th / (math.pi / 2 - th))
                sv = min(max(v + int(round(rng.standard_normal() * sigma)), 0), h - 1)
                su = min(max(u + int(round(rng.standard_normal() * sigma)), 0), w - 1)
            z = clean[sv, su]
            if math.isfinite(z) and axial > 0.0:
                th = min(theta[sv, su], max_inc)
                steep = th / (math.pi / 2 - th)
                sigma_z = axial * (ax_base + ax_quad * (z - ax_offset) ** 2 + ax_angle / math.sqrt(max(z, 1e-3)) * steep * steep)
                z += rng.standard_normal() * sigma_z
            if math.isfinite(z) and step > 0.0 and z > 0.0:
                z = bf / (max(round(bf / z / step), 1.0) * step)
            out[v, u] = z
    edges = out.copy()
    if shadow > 0.0:  # 4: the projector's shadow on the background beside each horizontal edge
        for v in range(h):
            for k in range(w - 1):
                u, n = (w - 1 - k, w - 2 - k) if left else (k, k + 1)  # near at u, the background at n
                near, far = edges[v, u], edges[v, n]
                if not (math.isfinite(near) and math.isfinite(far)) or far - near <= jump:
                    continue
                width = int(math.ceil(shadow * bf * (1.0 / near - 1.0 / far)))
                for j in range(1, width + 1):
                    c = u - j if left else u + j
                    if c < 0 or c >= w:
                        break
                    if edges[v, c] > near + jump:
                        out[v, c] = math.nan
    if flying > 0.0:  # 5: flying pixels between the two surfaces of an edge
        for v in range(h):
            for u in range(w):
                z = edges[v, u]
                best, other = jump, math.nan
                for dv, du in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                    vv, uu = v + dv, u + du
                    if 0 <= vv < h and 0 <= uu < w and math.isfinite(edges[vv, uu]) and abs(edges[vv, uu] - z) > best:
                        best, other = abs(edges[vv, uu] - z), edges[vv, uu]
                if math.isfinite(other) and math.isfinite(out[v, u]) and rng.random() < flying:
                    out[v, u] = z + rng.random() * (other - z)
    for v in range(h):  # 7: the sensor's range
        for u in range(w):
            if not (out[v, u] >= near_limit and out[v, u] <= far_limit):
                out[v, u] = math.nan
