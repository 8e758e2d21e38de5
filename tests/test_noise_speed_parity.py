"""The compiled sensor noise against a slow reference written from the module docstring alone.

The reference shares no code with depthnav.noise or depthnav.noise_kernels: plain Python floats
pixel by pixel, drawing from the generator through its public methods in the documented order
(per pixel in raster order: two normals for the lateral shift, one for the axial noise where the
source returns; then the flying pixels' uniforms; then the holes' binomial and integers). Every
output must be bit-identical and the generator must be left where the reference leaves it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from depthnav.config import CameraConfig
from depthnav.config.noise import PRESETS, NoiseConfig
from depthnav.noise import SensorNoise, apply_noise

CAMERA = CameraConfig(width=16, height=12, fx=15.8, fy=15.8, cx=7.5, cy=5.5)
H, W = CAMERA.height, CAMERA.width


def _reference_theta(z: np.ndarray) -> list[list[float]]:
    """Incidence angles, radians, 0 where no normal: the central (else one-sided) differences of
    the back-projected points along the row and the column, crossed."""
    a = [-(u - CAMERA.cx) / CAMERA.fx for u in range(W)]
    b = [-(v - CAMERA.cy) / CAMERA.fy for v in range(H)]
    ok = [[math.isfinite(float(z[v, u])) for u in range(W)] for v in range(H)]

    def diff(v: int, u: int, dv: int, du: int) -> tuple[float, float, float]:
        v1, u1, v0, u0 = v + dv, u + du, v - dv, u - du
        ahead, behind = v1 < H and u1 < W and ok[v1][u1], v0 >= 0 and u0 >= 0 and ok[v0][u0]
        if not ahead and not behind:
            return math.nan, math.nan, math.nan
        s = 0.5 if ahead and behind else 1.0
        v1, u1 = (v1, u1) if ahead else (v, u)
        v0, u0 = (v0, u0) if behind else (v, u)
        p1, p0 = float(z[v1, u1]), float(z[v0, u0])
        return s * (p1 - p0), s * (p1 * a[u1] - p0 * a[u0]), s * (p1 * b[v1] - p0 * b[v0])

    theta = [[0.0] * W for _ in range(H)]
    for v in range(H):
        for u in range(W):
            if not ok[v][u]:
                continue
            (x1, y1, z1), (x2, y2, z2) = diff(v, u, 0, 1), diff(v, u, 1, 0)
            nx, ny, nz = y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2
            norm = math.sqrt(nx * nx + ny * ny + nz * nz) * math.sqrt(1.0 + a[u] * a[u] + b[v] * b[v])
            if norm > 0.0 and math.isfinite(norm):
                theta[v][u] = math.acos(min(abs(nx + ny * a[u] + nz * b[v]) / norm, 1.0))
    return theta


def _reference_terms_1_3(z: np.ndarray, c: NoiseConfig, g: np.random.Generator) -> list[list[float]]:
    """Lateral shift, axial noise and disparity quantisation, pixel by pixel in raster order."""
    theta = _reference_theta(z)
    bf, step = c.baseline * CAMERA.fx, c.disparity_step * CAMERA.width / c.native_width
    out = [[0.0] * W for _ in range(H)]
    for v in range(H):
        for u in range(W):
            sv, su = v, u
            if c.lateral > 0:
                th = min(theta[v][u], c.max_incidence)
                sigma = c.lateral * (c.lateral_base + c.lateral_angle * th / (math.pi / 2 - th))
                sv = min(max(v + int(round(g.standard_normal() * sigma)), 0), H - 1)
                su = min(max(u + int(round(g.standard_normal() * sigma)), 0), W - 1)
            d = float(z[sv, su])
            if math.isfinite(d) and c.axial > 0:
                th = min(theta[sv][su], c.max_incidence)
                steep = th / (math.pi / 2 - th)
                e = d - c.axial_offset
                d += g.standard_normal() * (c.axial * (c.axial_base + c.axial_quadratic * (e * e)
                                                      + c.axial_angle / math.sqrt(max(d, 1e-3)) * steep * steep))
            if math.isfinite(d) and step > 0 and d > 0:
                d = bf / (max(round(bf / d / step), 1) * step)
            out[v][u] = d
    return out


def reference(depth: np.ndarray, c: NoiseConfig, g: np.random.Generator) -> np.ndarray:
    """The noisy (H, W) float32 image of the module docstring's terms 1-7, slowly."""
    z = np.asarray(depth, dtype=np.float64)
    if not c.active:
        return z.astype(np.float32)
    out = _reference_terms_1_3(z, c, g)
    edges = [row[:] for row in out]
    if c.shadow > 0:
        left = c.shadow_side == "left"
        for v in range(H):
            for k in range(W - 1):
                u, n = (W - 1 - k, W - 2 - k) if left else (k, k + 1)
                near, far = edges[v][u], edges[v][n]
                if math.isfinite(near) and math.isfinite(far) and far - near > c.edge_jump:
                    width = math.ceil(c.shadow * c.baseline * CAMERA.fx * (1 / near - 1 / far))
                    for col in (range(u - 1, max(u - width, 0) - 1, -1) if left else range(u + 1, min(u + width, W - 1) + 1)):
                        if edges[v][col] > near + c.edge_jump:
                            out[v][col] = math.nan
    if c.flying_rate > 0:
        for v in range(H):
            for u in range(W):
                here, best, other = edges[v][u], c.edge_jump, math.nan
                for vv, uu in ((v - 1, u), (v + 1, u), (v, u - 1), (v, u + 1)):
                    if 0 <= vv < H and 0 <= uu < W and math.isfinite(edges[vv][uu]) and abs(edges[vv][uu] - here) > best:
                        best, other = abs(edges[vv][uu] - here), edges[vv][uu]
                if math.isfinite(other) and math.isfinite(out[v][u]) and g.random() < c.flying_rate:
                    out[v][u] = here + g.random() * (other - here)
    result = np.array(out)
    result[~((result >= CAMERA.min_range) & (result <= CAMERA.max_range))] = np.nan
    if c.hole_rate > 0:
        for centre in g.integers(0, H * W, g.binomial(H * W, c.hole_rate)):
            v, u = divmod(int(centre), W)
            result[max(v - c.hole_radius, 0):v + c.hole_radius + 1, max(u - c.hole_radius, 0):u + c.hole_radius + 1] = np.nan
    return result.astype(np.float32)


def _images() -> dict[str, np.ndarray]:
    g = np.random.default_rng(2024)
    step = np.full((H, W), 3.2)
    step[:, 5:9] = 1.1  # a near object over a far background: shadows, flying pixels
    step[:2] = np.nan
    holes = g.uniform(0.5, 4.5, (H, W))
    holes[g.random((H, W)) < 0.15] = np.nan
    holes[3, 4], holes[7, 9], holes[9, 2] = np.inf, -np.inf, 7.0  # no return, and out of range
    v, u = np.mgrid[0:H, 0:W]
    return {"step": step, "holes": holes, "ramp": 0.8 + 0.25 * u + 0.05 * v, "none": np.full((H, W), np.nan)}


def _same_stream(a: np.random.Generator, b: np.random.Generator) -> bool:
    """Whether the two generators go on alike (32-bit buffered draws, then 64-bit ones)."""
    return np.array_equal(a.integers(0, 1000, 5), b.integers(0, 1000, 5)) and np.array_equal(a.random(5), b.random(5))


CONFIGS = {
    **PRESETS,
    "lateral": NoiseConfig(lateral=3.0), "axial": NoiseConfig(axial=4.0), "quantise": NoiseConfig(disparity_step=0.5),
    "shadow_left": NoiseConfig(shadow=2.0, shadow_side="left"), "shadow_right": NoiseConfig(shadow=2.0),
    "flying": NoiseConfig(flying_rate=0.8), "holes": NoiseConfig(hole_rate=0.03, hole_radius=2),
    "heavy_left": replace(PRESETS["kinect_heavy"], shadow_side="left", max_incidence=1.2),
}


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_every_term_matches_the_slow_reference_bit_for_bit(name):
    for image_name, image in _images().items():
        for seed in range(3):
            fast_g, slow_g = np.random.default_rng([seed, 7]), np.random.default_rng([seed, 7])
            fast, slow = apply_noise(image, CONFIGS[name], CAMERA, fast_g), reference(image, CONFIGS[name], slow_g)
            assert fast.dtype == np.float32 and np.array_equal(fast, slow, equal_nan=True), (image_name, seed)
            assert fast_g.bit_generator.state == slow_g.bit_generator.state, (image_name, seed)  # the stream goes on alike


def test_other_bit_generators_and_a_buffered_uint32_keep_the_stream():
    image, cfg = _images()["step"], CONFIGS["kinect_heavy"]
    for make in (lambda: np.random.Generator(np.random.SFC64(5)), lambda: np.random.Generator(np.random.MT19937(5))):
        fast_g, slow_g = make(), make()
        assert np.array_equal(apply_noise(image, cfg, CAMERA, fast_g), reference(image, cfg, slow_g), equal_nan=True)
        assert _same_stream(fast_g, slow_g)
    fast_g, slow_g = np.random.default_rng(9), np.random.default_rng(9)
    fast_g.integers(0, 10), slow_g.integers(0, 10)  # leaves 32 buffered bits for the holes' integers
    assert fast_g.bit_generator.state["has_uint32"] == 1
    assert np.array_equal(apply_noise(image, cfg, CAMERA, fast_g), reference(image, cfg, slow_g), equal_nan=True)
    assert fast_g.bit_generator.state == slow_g.bit_generator.state and _same_stream(fast_g, slow_g)


def test_the_compiled_pcg64_steps_are_numpys():
    from depthnav.noise_kernels import _double, _u64
    from numba import njit

    @njit
    def draw(inc: np.ndarray, lo: int, hi: int, out: np.ndarray) -> tuple[int, int]:
        pos = (lo, hi)
        for i in range(0, out.size, 2):
            bits, pos = _u64(inc, pos)
            out[i] = bits >> np.uint64(11)  # as next_double's 53 bits
            d, pos = _double(inc, pos)
            out[i + 1] = np.uint64(d * 9007199254740992.0)
        return pos

    g = np.random.default_rng(31)
    state = g.bit_generator.state["state"]
    low = (1 << 64) - 1
    out = np.empty(20_000, dtype=np.uint64)
    lo, hi = draw(np.array([state["inc"] & low, state["inc"] >> 64], dtype=np.uint64), np.uint64(state["state"] & low),
                  np.uint64(state["state"] >> 64), out)
    assert np.array_equal(out, g.bit_generator.random_raw(out.size) >> np.uint64(11))
    assert int(lo) | int(hi) << 64 == g.bit_generator.state["state"]["state"]


@pytest.mark.parametrize("threads", [None, 1, 2, 3, 16])
def test_a_batch_is_its_images_one_by_one_for_any_thread_count(threads):
    stack = np.stack([*_images().values()] * 3).astype(np.float32)
    keys = [(1, i) for i in range(len(stack))]
    sensor = SensorNoise(PRESETS["kinect"], CAMERA, "train/augment", seed=4)
    one_by_one = np.stack([sensor.image(image, *key) for image, key in zip(stack, keys)])
    assert np.array_equal(sensor.batch(stack, keys, threads=threads), one_by_one, equal_nan=True)
    assert np.array_equal(sensor.batch(stack[:1], keys[:1], threads=threads), one_by_one[:1], equal_nan=True)
