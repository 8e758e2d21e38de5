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

Every random draw comes from the generator given per image, in a fixed order (raster order:
the lateral shift's two normals, then the axial normal where the source pixel returns; then
the flying pixels' uniforms; then the holes), so the same seed gives the same noisy image
whatever else is in the batch, and :meth:`SensorNoise.batch` can spread a batch's images over
threads with the same result. The per-pixel work runs in compiled (numba) passes
(:mod:`depthnav.noise_kernels`) that release the GIL. With ``kinect``, on a shared 2-core AMD
EPYC VM (load average 0.5-0.9 while measured, but other tenants' bursts made single runs vary
by up to 1.5x): about 1 ms per 140x120 image (0.8-1.1 ms over runs, against 1.5-2.0 ms for the
previous version timed alongside), and over a batch of 256 about 0.65 ms wall, 1.1 ms CPU per
image on 2 threads.
"""

from __future__ import annotations

import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from depthnav import rng
from depthnav.camera import ray_slopes
from depthnav.config import CameraConfig
from depthnav.config.noise import NoiseConfig
from depthnav.noise_kernels import finish, incidence, ray_norms, sensor

_RAYS: dict[tuple[float, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_NO_HOLES = np.zeros(0, dtype=np.int64)
_LOW = (1 << 64) - 1
_POOL: dict[tuple[int, int], ThreadPoolExecutor] = {}
_POOL_LOCK = threading.Lock()


def _after_fork() -> None:
    """In a forked child the parent's pool threads are gone and its lock may be held: start over."""
    global _POOL_LOCK
    _POOL.clear()
    _POOL_LOCK = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork)

_WORK = threading.local()
"""Each thread's scratch images: allocating them afresh for every image costs page faults."""


def _rays(camera: CameraConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The camera's (W,) and (H,) ray slopes and (H, W) ray lengths, computed once per intrinsics."""
    key = (camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy)
    if key not in _RAYS:
        a, b = ray_slopes(camera)
        _RAYS[key] = (a, b, ray_norms(a, b))
    return _RAYS[key]


def incidence_angles(depth: np.ndarray, camera: CameraConfig) -> np.ndarray:
    """(H, W) angle between each pixel's ray and the surface normal, radians (0 facing the camera).

    Normals are the cross product of the back-projected points' central differences along the
    row and the column (one-sided where a neighbour is missing); pixels with no normal read 0.
    """
    z = np.ascontiguousarray(depth, dtype=np.float64)
    out = np.empty(z.shape)
    incidence(z, *_rays(camera), out)
    return out


def _scratch(shape: tuple[int, int]) -> np.ndarray:
    """This thread's (4, H, W) float64 scratch for images of ``shape``."""
    work = getattr(_WORK, "work", None)
    if work is None or work.shape[1:] != shape:
        work = _WORK.work = np.empty((4, *shape))
    return work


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
    params = np.array([cfg.lateral, cfg.lateral_base, cfg.lateral_angle, cfg.axial, cfg.axial_base,
                       cfg.axial_quadratic, cfg.axial_offset, cfg.axial_angle, cfg.max_incidence,
                       cfg.baseline * camera.fx, cfg.disparity_step * camera.width / cfg.native_width,
                       cfg.shadow, 1.0 if cfg.shadow_side == "left" else 0.0, cfg.edge_jump, cfg.flying_rate])
    noisy = _sensor(clean, params, camera, rng)
    centres = _NO_HOLES
    if cfg.hole_rate > 0:  # about hole_rate x pixels holes, centred anywhere
        centres = rng.integers(0, h * w, rng.binomial(h * w, cfg.hole_rate))
    return finish(noisy, camera.min_range, camera.max_range, centres, cfg.hole_radius)


def _sensor(clean: np.ndarray, params: np.ndarray, camera: CameraConfig,
            rng: np.random.Generator) -> np.ndarray:
    """Terms 1-5 of ``clean`` (H, W) metres ((H, W) float64, this thread's scratch), drawing from
    ``rng`` exactly the bits ``Generator.standard_normal()`` and ``random()`` calls in raster
    order would. A PCG64's state is stepped in the compiled loop and written back after (its
    buffered 32 bits untouched); any other bit generator is called through numba."""
    bitgen, work = rng.bit_generator, _scratch(clean.shape)
    if type(bitgen) is not np.random.PCG64:
        sensor(clean, *_rays(camera), params, bitgen, 0, work)
        return work[0]
    state = bitgen.state
    s, inc = state["state"]["state"], state["state"]["inc"]
    lo, hi = sensor(clean, *_rays(camera), params, np.array([inc & _LOW, inc >> 64], dtype=np.uint64),
                    (np.uint64(s & _LOW), np.uint64(s >> 64)), work)
    bitgen.state = {**state, "state": {"state": int(lo) | int(hi) << 64, "inc": inc}}
    return work[0]


def noise_threads() -> int:
    """Threads :meth:`SensorNoise.batch` spreads images over: torch's intra-op count where torch
    is loaded (1 in DataLoader workers), else the CPUs this process may run on."""
    torch = sys.modules.get("torch")
    if torch is not None and hasattr(torch, "get_num_threads"):
        return max(1, int(torch.get_num_threads()))
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def _pool(threads: int) -> ThreadPoolExecutor:
    """This process's pool of ``threads`` threads (a forked child, e.g. a DataLoader worker,
    makes its own: threads do not survive a fork)."""
    key = (os.getpid(), threads)
    with _POOL_LOCK:
        if key not in _POOL:
            _POOL[key] = ThreadPoolExecutor(threads, thread_name_prefix="depthnav-noise")
        return _POOL[key]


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

    def batch(self, depth: np.ndarray, keys: list[tuple[int, ...]], threads: int | None = None) -> np.ndarray:
        """(N, H, W) float32 noisy copies of ``depth`` (N, H, W), image i keyed by ``keys[i]``,
        spread over ``threads`` threads (default :func:`noise_threads`). Each image draws from its
        own generator, so the result is the same for any thread count."""
        out = np.empty(np.shape(depth), dtype=np.float32)
        count = min(len(out), len(keys))
        threads = max(1, min(noise_threads() if threads is None else threads, count))

        def part(first: int) -> None:  # images first, first + threads, ...
            for i in range(first, count, threads):
                out[i] = self.image(depth[i], *keys[i])

        if threads == 1:
            part(0)
        else:
            for done in [_pool(threads).submit(part, t) for t in range(threads)]:
                done.result()
        return out


class NoisyRenderer:
    """A renderer whose every image passes through ``noise``: image n is keyed by (*``key``, n)."""

    def __init__(self, renderer: Any, noise: SensorNoise, *key: int) -> None:
        self.renderer, self.noise, self.key, self.count = renderer, noise, key, 0

    def render(self, *args: Any, **kwargs: Any) -> np.ndarray:
        depth = self.renderer.render(*args, **kwargs)
        self.count += 1
        return self.noise.image(depth, *self.key, self.count)
