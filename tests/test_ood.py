"""The out-of-distribution check: calibrated on a camera's own images, it passes held-out images
of that camera and flags those of a camera mounted higher or tilted; its reference survives the
model file's JSON exactly, and export calibrates it on the checkpoint's training images."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from conftest import tiny_config
from depthnav.config import PreprocessConfig
from depthnav.ood import (band_shares, calibrate, check_frame, effective_stats, reference_from_meta,
                          reference_to_meta, row_bands)
from depthnav.sensor import scene_renderer
from depthnav.stats import PixelStats

PRE = PreprocessConfig()


def _images(n: int, seed: int, **camera: float) -> np.ndarray:
    """(n, H, W) depth of n three-can scenes drawn from ``seed``, with camera overrides."""
    cfg = tiny_config(renderer="raycast", **{f"camera__{k}": v for k, v in camera.items()})
    renderer = scene_renderer("raycast", cfg.robot, cfg.camera, cfg.scene)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        cans = np.column_stack([rng.uniform(1, 5, 3), rng.uniform(-3, 3, 3), np.full(3, 0.229), np.full(3, 0.737)])
        out.append(renderer.render(cans))
    renderer.close()
    return np.stack(out)


@pytest.fixture(scope="module")
def reference():
    train = _images(400, 0)
    stats = PixelStats.of(train)
    m, s = effective_stats(stats.mean, stats.std, stats.valid_fraction, PRE.fill, PRE.min_std)
    return calibrate([train[:150], train[150:]], m, s, PRE.fill, {"files": ["synthetic"]})


def test_held_out_images_of_the_same_camera_pass(reference):
    checks = [check_frame(reference, image) for image in _images(60, 1)]
    assert not any(c.flagged for c in checks)
    assert reference.calibration["images"] == 400


@pytest.mark.parametrize("camera", [dict(mount_z=0.397), dict(pitch=0.1745), dict(pitch=-0.1745)],
                         ids=["10cm-higher", "10deg-down", "10deg-up"])
def test_another_mount_is_flagged_in_every_image(reference, camera):
    checks = [check_frame(reference, image) for image in _images(30, 1, **camera)]
    assert all(c.flagged for c in checks)
    worst = checks[0]
    text = worst.describe(reference)
    assert text.startswith(f"rows {worst.rows[0]}-{worst.rows[1] - 1}: ") and "than in training" in text


def test_band_shares_count_what_lies_beyond_the_bound_by_hand():
    mean = np.full((4, 2), 2.0, np.float32)
    std = np.full((4, 2), 0.1, np.float32)
    depth = np.array([[2.0, 2.0], [2.7, 2.0], [1.3, np.nan], [2.0, 2.0]], np.float32)  # NaN reads 5 m
    shares = band_shares(depth, mean, std, 5.0, 6.0, row_bands(4, 2))[0]
    assert shares.tolist() == [[0.25, 0.0], [0.25, 0.25]]


def test_the_reference_round_trips_through_json_exactly(reference):
    back = reference_from_meta(json.loads(json.dumps(reference_to_meta(reference))))
    assert np.array_equal(back.mean, reference.mean) and np.array_equal(back.std, reference.std)
    assert np.array_equal(back.limits, reference.limits) and np.array_equal(back.bands, reference.bands)
    with pytest.raises(ValueError, match="ood version"):
        reference_from_meta({**reference_to_meta(reference), "version": 99})


def test_export_calibrates_on_the_checkpoints_training_images(compact_runs, tiny_dataset):
    model = compact_runs.model()
    with zipfile.ZipFile(model) as z:
        name = next(n for n in z.namelist() if n.endswith("extra/depthnav.json"))
        meta = json.loads(z.read(name))
    ref = reference_from_meta(meta["ood"])
    assert ref.calibration["files"] == [str(tiny_dataset)] and ref.calibration["role"] == "training"
    assert ref.calibration["images"] == 30 and ref.mean.shape == tuple(meta["image_size"])
