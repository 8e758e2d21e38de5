"""The depth-sensor noise models: each term against its formula, seeding, presets and settings files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from depthnav.config import CameraConfig
from depthnav.config.noise import PRESETS, NoiseConfig, resolve_noise
from depthnav.errors import ConfigError
from depthnav.noise import SensorNoise, apply_noise, incidence_angles

CAMERA = CameraConfig()
H, W = CAMERA.height, CAMERA.width


def _plane(normal: np.ndarray, offset: float) -> np.ndarray:
    """(H, W) z-depth of the plane normal . p = offset (p from the optical centre), NaN behind."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    rays = np.stack([np.ones_like(u), -(u - CAMERA.cx) / CAMERA.fx, -(v - CAMERA.cy) / CAMERA.fy], axis=-1)
    s = offset / (rays @ normal)
    return np.where(s > 0, s, np.nan), rays


def test_incidence_angles_of_a_tilted_plane_match_the_geometry():
    normal = np.array([-math.cos(0.9), math.sin(0.9), 0.2])  # a wall turned 0.9 rad, leaning a little
    normal /= np.linalg.norm(normal)
    depth, rays = _plane(normal, -2.0)
    theta = incidence_angles(depth, CAMERA)
    exact = np.arccos(np.abs(rays @ normal) / np.linalg.norm(rays, axis=-1))
    valid = np.isfinite(depth)
    assert valid.mean() > 0.9
    assert np.abs(theta - exact)[valid].max() < 1e-6
    assert theta[valid].min() > 0.3 and theta[valid].max() > 1.3  # a real spread of angles


def test_the_none_preset_passes_images_through_unchanged():
    depth, _ = _plane(np.array([-1.0, 0.0, 0.0]), -3.0)
    depth[10:20, 30:40] = np.nan
    out = apply_noise(depth, PRESETS["none"], CAMERA, np.random.default_rng([0]))
    assert out.dtype == np.float32 and np.array_equal(out, depth.astype(np.float32), equal_nan=True)


@pytest.mark.parametrize("z", [1.0, 2.0, 4.0])
def test_axial_noise_has_nguyens_sigma_facing_a_wall(z):
    depth = np.full((H, W), z)  # a wall square to the optical axis: incidence under 0.5 rad
    cfg = NoiseConfig(axial=1.0)
    out = np.concatenate([apply_noise(depth, cfg, CAMERA, np.random.default_rng([1, i])).ravel() for i in range(4)])
    sigma = 0.0012 + 0.0019 * (z - 0.4) ** 2  # the angle term stays below 2e-5 m here
    assert abs(float(np.mean(out)) - z) < 4 * sigma / math.sqrt(out.size) + 1e-6  # float32 rounding
    assert float(np.std(out)) == pytest.approx(sigma, rel=0.03)


def test_disparity_is_quantised_and_depth_resolution_grows_with_its_square():
    cfg = NoiseConfig(disparity_step=0.125)
    step = 0.125 * W / 640
    bf = cfg.baseline * CAMERA.fx
    ramp = np.linspace(0.5, 4.5, H * W).reshape(H, W)  # finer than any depth level
    out = apply_noise(ramp, cfg, CAMERA, np.random.default_rng([0])).astype(np.float64)
    disparity = bf / out / step
    assert np.abs(disparity - np.round(disparity)).max() < 1e-3  # float32 depth: a thousandth of a step
    levels = np.unique(out)
    gaps = np.diff(levels)
    for z in (1.0, 4.0):  # the spacing of depth levels is z^2 step / (b f)
        near = np.argmin(np.abs(levels[:-1] - z))
        assert gaps[near] == pytest.approx(z * z * step / bf, rel=0.05)


def _step_scene(near: float = 1.0, far: float = 3.0) -> np.ndarray:
    depth = np.full((H, W), far)
    depth[:, 50:80] = near
    return depth


@pytest.mark.parametrize("side", ["right", "left"])
def test_the_projector_shadow_is_the_disparity_difference_wide_on_one_side(side):
    cfg = NoiseConfig(shadow=1.0, shadow_side=side)
    out = apply_noise(_step_scene(), cfg, CAMERA, np.random.default_rng([0]))
    width = math.ceil(cfg.baseline * CAMERA.fx * (1 / 1.0 - 1 / 3.0))  # 7 px
    missing = np.isnan(out)
    band = slice(80, 80 + width) if side == "right" else slice(50 - width, 50)
    assert missing[:, band].all()
    assert missing.sum() == H * width  # nothing else: the foreground and the other side are intact
    assert np.array_equal(out[:, 50:80], np.ones((H, 30), np.float32))


def test_flying_pixels_lie_between_the_two_surfaces_at_edges_only():
    cfg = NoiseConfig(flying_rate=1.0)
    clean = _step_scene()
    out = apply_noise(clean, cfg, CAMERA, np.random.default_rng([3])).astype(np.float64)
    changed = out != clean
    assert set(np.nonzero(changed.any(axis=0))[0]) <= {49, 50, 79, 80}  # the pixels on either side of each edge
    assert changed[:, [49, 50, 79, 80]].mean() > 0.95
    assert np.all((out[changed] > 1.0) & (out[changed] < 3.0))


def test_holes_are_squares_at_the_rate_asked_and_the_range_is_kept():
    cfg = NoiseConfig(hole_rate=0.002, hole_radius=1)
    depth = np.full((H, W), 2.0)
    depth[:, :5] = 6.0  # beyond the 5 m range
    draws = [apply_noise(depth, cfg, CAMERA, np.random.default_rng([4, i])) for i in range(10)]
    out = draws[0]
    assert all(np.isnan(d[:, :5]).all() for d in draws)
    holes = np.mean([np.isnan(d[:, 8:-2]).mean() for d in draws])
    expected = 1 - (1 - 0.002) ** 9  # a pixel is missing when any of 9 centres around it was drawn
    assert holes == pytest.approx(expected, rel=0.15)
    v, u = np.nonzero(np.isnan(out[1:-1, 8:-2]))  # every missing interior pixel sits in a 3x3 hole
    padded = np.pad(np.isnan(out), 1)
    assert all(padded[r:r + 4, c + 8:c + 12].sum() >= 4 for r, c in zip(v[:50], u[:50]))


def test_the_same_seed_and_key_give_the_same_noisy_image():
    depth = _step_scene(1.5, 4.0)
    noise = SensorNoise(PRESETS["kinect"], CAMERA, "train/augment", seed=5)
    first, again, other = noise.image(depth, 2, 7), noise.image(depth, 2, 7), noise.image(depth, 2, 8)
    assert np.array_equal(first, again, equal_nan=True)
    assert not np.array_equal(first, other, equal_nan=True)
    batch = noise.batch(np.stack([depth, depth]), [(2, 8), (2, 7)])  # independent of the batch around it
    assert np.array_equal(batch[1], first, equal_nan=True) and np.array_equal(batch[0], other, equal_nan=True)
    heavy = SensorNoise(PRESETS["kinect_heavy"], CAMERA, "train/augment", seed=5).image(depth, 2, 7)
    clean = depth.astype(np.float32)
    for noisy in (first, heavy):
        assert np.isfinite(noisy).mean() < np.isfinite(clean).mean()  # shadows, holes
    both = np.isfinite(first) & np.isfinite(heavy)
    assert np.nanmean(np.abs(heavy - clean)[both]) > np.nanmean(np.abs(first - clean)[both])


def test_the_shipped_noise_file_spells_out_the_kinect_preset():
    from pathlib import Path

    shipped = Path(__file__).resolve().parents[1] / "configs" / "noise" / "kinect_v1.yaml"
    assert resolve_noise(str(shipped)) == PRESETS["kinect"]


def test_noise_files_compose_on_a_preset_and_bad_settings_are_one_line_errors(tmp_path):
    f = tmp_path / "mine.yaml"
    f.write_text("preset: kinect\nhole_rate: 0.01\n")
    mine = resolve_noise(str(f))
    assert mine.hole_rate == 0.01 and mine.axial == PRESETS["kinect"].axial and mine.shadow == 1.0
    f.write_text("axial: 0.5\n")
    assert resolve_noise(str(f)) == NoiseConfig(axial=0.5)  # the base is none
    for text, message in (("preset: kinect_v9\n", "preset must be one of none, kinect, kinect_heavy"),
                          ("hole_rate: 2\n", "noise.hole_rate is a probability"),
                          ("axial: -1\n", "noise.axial"), ("shadow_side: up\n", "shadow_side must be left or right"),
                          ("blur: 1\n", "unknown config key 'noise.blur'")):
        f.write_text(text)
        with pytest.raises(ConfigError, match=message):
            resolve_noise(str(f))
    with pytest.raises(ConfigError, match=r"--augment 'kinekt' is neither a preset \(none, kinect, kinect_heavy\)"):
        resolve_noise("kinekt", "--augment")
