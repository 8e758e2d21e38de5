"""Tilted cameras (camera.pitch, camera.roll): rays, both MuJoCo renderers, the floor projection
and the PiPS check, against closed forms and brute force; and how the settings are stored."""

from __future__ import annotations

import dataclasses
import math

import h5py
import numpy as np
import pytest
import yaml

from depthnav.camera import angle_columns, pixel_rays, project_floor_points, ray_slopes
from depthnav.collision import PerceptionChecker, checked_radius
from depthnav.config import CameraConfig, LabelConfig, RobotConfig, TrajectoryConfig
from depthnav.errors import ConfigError, DepthnavError
from depthnav.generate.stage import generate
from depthnav.sensor import make_renderer
from depthnav.tilted_pips import TiltedPips
from depthnav.trajectory import trajectory_poses
from conftest import tiny_config

ROBOT, LABELS = RobotConfig(), LabelConfig()
POSES = trajectory_poses(TrajectoryConfig(), ROBOT)
ODD = dict(width=141, height=121, cx=70.0, cy=60.0)
"""An odd-sized camera whose centre pixel lies on the optical axis."""


def tilted(**changes: float) -> CameraConfig:
    return dataclasses.replace(CameraConfig(), **changes)


def test_a_level_cameras_rays_are_the_plain_slopes_bit_for_bit():
    cam = CameraConfig()
    a, b = ray_slopes(cam)
    rays = pixel_rays(cam)
    assert np.array_equal(rays[..., 0], np.ones((cam.height, cam.width)))
    assert np.array_equal(rays[..., 1], np.broadcast_to(a, (cam.height, cam.width)))
    assert np.array_equal(rays[..., 2], np.broadcast_to(b[:, None], (cam.height, cam.width)))


@pytest.mark.parametrize("kind, tol", [("raycast", 1e-5), ("gl", 5e-3)])
@pytest.mark.parametrize("pitch", [0.1745, 0.35])
def test_a_pitched_camera_sees_the_floor_on_its_axis_at_mount_height_over_sin_pitch(kind, tol, pitch):
    cam = tilted(pitch=pitch, mount_z=0.4, **ODD)
    renderer = make_renderer(kind, ROBOT, cam, 0)
    depth = renderer.render(np.zeros((0, 4)))
    renderer.close()
    assert depth[60, 70] == pytest.approx(0.4 / math.sin(pitch), abs=tol)
    # Down the centre column, row v's ray (1, 0, b) meets the floor at z-depth mz / (sin p - b cos p).
    b = -(np.arange(cam.height) - cam.cy) / cam.fy
    with np.errstate(divide="ignore"):
        t = 0.4 / (math.sin(pitch) - b * math.cos(pitch))
    expected = np.where((t >= cam.min_range) & (t <= cam.max_range), t, np.nan)
    assert np.array_equal(np.isnan(depth[:, 70]), np.isnan(expected))
    assert np.nanmax(np.abs(depth[:, 70] - expected) / expected) < tol


@pytest.mark.parametrize("pitch, roll", [(0.1745, 0.0), (-0.1, 0.12), (0.3, -0.2)])
def test_gl_floor_returns_lie_on_the_floor_along_our_rays(pitch, roll):
    """MuJoCo's GL camera is oriented by its MJCF xyaxes alone; every floor return it reports,
    put back along our pixel rays, lands on z = 0: both agree on the camera frame."""
    cam = tilted(pitch=pitch, roll=roll, mount_z=0.35)
    renderer = make_renderer("gl", ROBOT, cam, 0)
    depth = renderer.render(np.zeros((0, 4)))
    renderer.close()
    points = np.array([cam.mount_x, 0.0, cam.mount_z]) + depth[..., None] * pixel_rays(cam)
    floor = np.isfinite(depth)
    assert floor.sum() > 2000
    assert np.abs(points[floor][:, 2]).max() < 5e-3


def test_gl_and_raycast_agree_for_a_tilted_rolled_camera():
    cam = tilted(pitch=0.1745, roll=0.05, mount_z=0.4)
    cans = np.array([[2.0, 0.3, 0.229, 0.737], [3.0, -1.0, 0.229, 0.737], [1.4, 1.0, 0.229, 0.737]])
    images = {}
    for kind in ("gl", "raycast"):
        renderer = make_renderer(kind, ROBOT, cam, 3)
        images[kind] = renderer.render(cans)
        renderer.close()
    gl, ray = images["gl"], images["raycast"]
    both = np.isfinite(gl) & np.isfinite(ray)
    assert (np.isfinite(gl) != np.isfinite(ray)).mean() < 1e-3
    assert np.median(np.abs(gl[both] - ray[both])) < 1e-3


def test_floor_points_project_back_to_the_pixels_whose_rays_hit_them():
    cam = tilted(pitch=0.2, roll=0.1, mount_z=0.45)
    rays = pixel_rays(cam)
    down = rays[..., 2] < -1e-3
    s = -cam.mount_z / rays[..., 2][down]
    hit = np.array([cam.mount_x, 0.0])[None] + s[:, None] * rays[down][:, :2]
    uv = project_floor_points(hit, cam)
    v, u = np.nonzero(down)
    assert np.allclose(uv[:, 0], u, atol=1e-9) and np.allclose(uv[:, 1], v, atol=1e-9)


def test_a_headings_vanishing_column_is_where_its_far_floor_points_go():
    cam = tilted(pitch=0.15, roll=0.08)
    angles = np.array([-0.3, 0.0, 0.25])
    far = 1e6 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    assert np.allclose(angle_columns(angles, cam), project_floor_points(far, cam)[:, 0], atol=1e-3)
    level = CameraConfig()
    assert np.array_equal(angle_columns(angles, level), level.cx - level.fx * np.tan(angles))


def _far_end(pose: np.ndarray, cam: CameraConfig) -> np.ndarray:
    """(H, W) z-depth where each pixel's ray leaves the checked solid at ``pose`` (NaN where its
    stretch inside is empty), in float64 numpy from the rays alone."""
    r = pixel_rays(cam)
    ox, oy, oz = cam.mount_x - pose[0], -pose[1], cam.mount_z
    radius = checked_radius(ROBOT)
    a = r[..., 0] ** 2 + r[..., 1] ** 2
    b = 2 * (ox * r[..., 0] + oy * r[..., 1])
    c = ox * ox + oy * oy - radius * radius
    disc = b * b - 4 * a * c
    root = np.sqrt(np.maximum(disc, 0))
    c_in = np.where(disc > 0, (-b - root) / (2 * a), np.inf)
    c_out = np.where(disc > 0, (-b + root) / (2 * a), -np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (ROBOT.floor_tolerance - oz) / r[..., 2], (ROBOT.height - oz) / r[..., 2]
    inside = ROBOT.floor_tolerance <= oz <= ROBOT.height
    flat = r[..., 2] == 0
    s_in = np.where(flat, -np.inf if inside else np.inf, np.minimum(t1, t2))
    s_out = np.where(flat, np.inf if inside else -np.inf, np.maximum(t1, t2))
    lo, hi = np.maximum(np.maximum(c_in, s_in), 0), np.minimum(c_out, s_out)
    return np.where(lo < hi, hi, np.nan)


@pytest.mark.parametrize("changes", [dict(pitch=0.1745, mount_z=0.4), dict(pitch=-0.12, roll=0.15),
                                     dict(mount_z=0.6, pitch=0.25)], ids=["down", "up-rolled", "above-the-body"])
def test_tilted_pips_equals_brute_force_over_every_pixel(changes):
    cam = tilted(**changes)
    rng = np.random.default_rng(7)
    n = 120
    x = np.concatenate([rng.uniform(-0.3, LABELS.min_check_x, 10), rng.uniform(LABELS.min_check_x, 0.15, 20),
                        rng.uniform(0.15, 1.5, 45), rng.uniform(1.5, 5.0, 45)])
    poses = np.column_stack([x, rng.uniform(-1.5, 1.5, n), np.zeros(n)])
    checker = PerceptionChecker(poses, ROBOT, cam, LABELS)
    assert checker.tilted is not None
    far = np.stack([_far_end(p, cam) for p in poses])
    checked = poses[:, 0] > LABELS.min_check_x
    renderer = make_renderer("raycast", ROBOT, cam, 3)
    hits = free = ambiguous = 0
    for i in range(10):
        heights = rng.choice([0.02, 0.3, 0.737, 1.2], 3)
        cans = np.column_stack([rng.uniform(0.8, 4, 3), rng.uniform(-1.5, 1.5, 3), np.full(3, 0.229), heights])
        depth = renderer.render(cans).astype(np.float64)
        if i >= 7:  # scattered returns anywhere, the top of the solid's band included
            depth = np.full(depth.shape, np.nan)
            depth.flat[rng.choice(depth.size, 60, replace=False)] = rng.uniform(0.05, 5.0, 60)
        fast = checker.check(depth)
        with np.errstate(invalid="ignore"):
            sure = checked & np.any(depth < far - 1e-5, axis=(1, 2))
            maybe = checked & np.any(depth < far + 1e-5, axis=(1, 2))
        decided = sure == maybe
        assert not fast[~checked].any()
        assert np.array_equal(fast[decided], sure[decided])
        ambiguous += int((~decided).sum())
        hits += int((decided & sure).sum())
        free += int((decided & checked & ~sure).sum())
    assert ambiguous <= 3 and hits > 60 and free > 200, (ambiguous, hits, free)


def test_the_general_check_equals_the_level_fast_path_on_a_level_camera():
    cam = CameraConfig()
    fast = PerceptionChecker(POSES, ROBOT, cam, LABELS, precompute=True)
    general = TiltedPips(checked_radius(ROBOT), ROBOT, cam, LABELS.min_check_x)
    renderer = make_renderer("raycast", ROBOT, cam, 3)
    rng = np.random.default_rng(3)
    collided = 0
    for _ in range(25):
        cans = np.column_stack([rng.uniform(1, 5, 3), rng.uniform(-3, 3, 3), np.full(3, 0.229), np.full(3, 0.737)])
        depth = renderer.render(cans)
        expected = fast.check(depth)
        assert np.array_equal(general.check(fast.trajectories, depth, False).reshape(expected.shape), expected)
        assert np.array_equal(general.check(fast.trajectories, depth, True).reshape(expected.shape),
                              fast.check(depth, first_only=True))
        collided += int(expected.any(axis=1).sum())
    assert collided > 100


def test_tilt_keys_are_stored_only_for_a_tilted_camera(tmp_path):
    level, tilt = tmp_path / "level.h5", tmp_path / "tilt.h5"
    generate(tiny_config(samples=6, renderer="raycast"), level, workers=1, progress=False)
    generate(tiny_config(samples=6, renderer="raycast", camera__pitch=0.1745), tilt, workers=1, progress=False)
    with h5py.File(level) as a, h5py.File(tilt) as b:
        stored_level = yaml.safe_load(a.attrs["config"])["camera"]
        stored_tilt = yaml.safe_load(b.attrs["config"])["camera"]
        assert "pitch" not in stored_level and "roll" not in stored_level
        assert stored_tilt["pitch"] == 0.1745 and stored_tilt["roll"] == 0.0
        # The scenes and the world's labels do not depend on the camera; the images and PiPS do.
        assert np.array_equal(a["scene/obstacles"][:], b["scene/obstacles"][:])
        assert np.array_equal(a["labels/world/distance"][:], b["labels/world/distance"][:])
        assert not np.array_equal(a["depth"][:], b["depth"][:], equal_nan=True)


@pytest.mark.parametrize("key, value", [("pitch", 1.2), ("roll", -0.9), ("pitch", "nan")])
def test_out_of_range_tilts_are_config_errors(key, value):
    with pytest.raises(ConfigError, match=f"camera.{key}"):
        tiny_config(**{f"camera__{key}": value})


@pytest.mark.parametrize("key, example", [("pitch", "10 deg down is pitch: 0.1745"),
                                          ("roll", "5 deg with the image's left side up is roll: 0.0873")])
def test_an_out_of_range_tilt_is_shown_an_example_of_its_own_key(key, example):
    with pytest.raises(ConfigError) as caught:
        tiny_config(**{f"camera__{key}": 1.5})
    assert str(caught.value).endswith(example)


def test_the_analytic_renderer_refuses_a_tilted_camera_and_names_the_others():
    with pytest.raises(DepthnavError, match="--renderer raycast"):
        make_renderer("analytic", ROBOT, tilted(pitch=0.1), 3)
