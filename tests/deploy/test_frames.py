"""The one path every frame takes to the model's format (:mod:`depthnav.deploy.frames`): the
resampling along the same rays against a brute-force reference built from the model camera's
own pixel rays (:func:`depthnav.camera.pixel_rays`), the field-of-view padding and refusal at
closed-form sizes, the range cut, and the undistortion against a frame rendered through a lens
of known distortion (inverted here by Newton's method, code the implementation does not share)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from depthnav.camera import pixel_rays
from depthnav.config import CameraConfig
from depthnav.deploy.frames import (FOV_MARGIN, Intrinsics, camera_intrinsics, cut_range, frame_map,
                                    parse_depth_scale, source_for)
from depthnav.errors import DepthnavError

MODEL = CameraConfig()
D435 = Intrinsics(615.0, 615.0, 319.5, 239.5, 640, 480)
"""A RealSense D435-like depth camera: 640x480, fx = fy = 615 (42.6 deg vertical, the model's 46.8)."""


def reference(source: Intrinsics, frame: np.ndarray, camera: CameraConfig = MODEL) -> np.ndarray:
    """Brute force: each model pixel's ray (robot frame: forward, left, up) to the nearest source
    pixel, pixel by pixel; NaN where it lands outside the frame."""
    rays = pixel_rays(camera)
    out = np.full((camera.height, camera.width), np.nan, np.float32)
    for v in range(camera.height):
        for u in range(camera.width):
            _, left, up = rays[v, u]
            col = int(math.floor(source.cx - source.fx * left + 0.5))
            row = int(math.floor(source.cy - source.fy * up + 0.5))
            if 0 <= col < source.width and 0 <= row < source.height:
                out[v, u] = frame[row, col]
    return out


def index_frame(source: Intrinsics) -> np.ndarray:
    """A frame whose every pixel holds a distinct value in the sensor's range (0.5-4.5 m)."""
    n = source.width * source.height
    return (0.5 + 4.0 * np.arange(n, dtype=np.float64) / n).reshape(source.height, source.width).astype(np.float32)


def test_a_frame_of_the_models_camera_passes_unchanged():
    frame = index_frame(camera_intrinsics(MODEL))
    mapping = frame_map(source_for(frame.shape, None, MODEL, "x"), MODEL, "x")
    assert np.array_equal(mapping.apply(frame, "x"), frame) and not mapping.warnings and not mapping.notes


@pytest.mark.parametrize("source", [Intrinsics(250.0, 250.0, 159.5, 119.5, 320, 240),
                                    Intrinsics(200.0, 210.0, 165.2, 118.7, 320, 240),
                                    Intrinsics(2 * 138.565, 2 * 138.565, 139.5, 119.5, 280, 240)])
def test_resampling_reads_the_nearest_pixel_on_each_models_ray(source):
    frame = index_frame(source)
    got = frame_map(source, MODEL, "x").apply(frame, "x")
    assert np.array_equal(got, reference(source, frame), equal_nan=True)
    assert not np.isnan(got).any()  # each covers the model's field of view


def test_a_d435_frame_is_padded_top_and_bottom_with_one_warning():
    frame = index_frame(D435)
    mapping = frame_map(D435, MODEL, "d435.npy")
    got = mapping.apply(frame, "d435.npy")
    assert np.array_equal(got, reference(D435, frame), equal_nan=True)
    # Closed form: a model row is seen when its ray's slope is within the D435's half-height / fy.
    slope = np.abs(np.arange(MODEL.height) - MODEL.cy) / MODEL.fy
    seen = np.floor(D435.cy + D435.fy * slope + 0.5) < D435.height
    assert np.array_equal(~np.isnan(got).all(axis=1), seen) and not np.isnan(got[seen]).any()
    short = math.degrees(math.atan(60 / MODEL.fy)) - math.degrees(math.atan(240 / 615))
    model_fov = 2 * math.degrees(math.atan(60 / MODEL.fy))
    assert len(mapping.warnings) == 1
    line = mapping.warnings[0]
    assert f"the top by {short:.1f} deg ({100 * short / model_fov:.1f}% of the model's {model_fov:.1f} deg vertical)" \
        in line and "the bottom by" in line and "left" not in line and "right" not in line
    assert f"the {int((~seen).sum()) * MODEL.width} model pixels it does not see are padded with no return" in line


def test_a_shortfall_on_one_side_names_that_side():
    off = Intrinsics(615.0, 615.0, 319.5, 200.0, 640, 480)  # principal point high: the top falls short
    line = frame_map(off, MODEL, "x").warnings[0]
    assert "the top by" in line and "bottom" not in line


def test_a_field_of_view_short_by_more_than_the_margin_is_refused():
    narrow = Intrinsics(820.0, 820.0, 319.5, 239.5, 640, 480)  # about 24% short vertically, 20% horizontally
    theirs_h, theirs_v = (2 * math.degrees(math.atan(n / 820)) for n in (320, 240))
    with pytest.raises(DepthnavError) as err:
        frame_map(narrow, MODEL, "narrow.npy")
    text = str(err.value)
    assert f"({theirs_h:.1f} x {theirs_v:.1f} deg, horizontal x vertical" in text
    assert "falls short of the model's (53.6 x 46.8 deg)" in text and "vertically by" in text
    assert f"more than the {100 * FOV_MARGIN:.0f}% padded" in text and "\n" not in text
    tall = Intrinsics(615.0, 820.0, 319.5, 239.5, 640, 480)  # only the vertical axis beyond the margin
    with pytest.raises(DepthnavError, match="vertically by") as err:
        frame_map(tall, MODEL, "x")
    assert "horizontally" not in str(err.value)


def test_the_range_cut_makes_returns_outside_the_sensors_range_no_return():
    depth = np.array([[0.1, 0.4, 2.0, 5.0, 5.01, 12.0, np.nan]], np.float32)
    cut = cut_range(depth, MODEL)
    assert np.array_equal(cut, np.array([[np.nan, 0.4, 2.0, 5.0, np.nan, np.nan, np.nan]], np.float32), equal_nan=True)
    frame = np.full((MODEL.height, MODEL.width), 7.5, np.float32)
    assert np.isnan(frame_map(camera_intrinsics(MODEL), MODEL, "x").apply(frame, "x")).all()


def test_a_frame_of_another_size_needs_intrinsics():
    with pytest.raises(DepthnavError, match=r"x.npy is 640x480 but the model takes 140x120 .* give the frame's "
                                            r"camera with --intrinsics fx,fy,cx,cy"):
        source_for((480, 640), None, MODEL, "x.npy")
    given = Intrinsics(615.0, 615.0, 319.5, 239.5)
    assert source_for((480, 640), given, MODEL, "x.npy") == D435


@pytest.mark.parametrize(("text", "scale"), [(None, 1000.0), ("mm", 1000.0), ("tum", 5000.0), ("m", 1.0),
                                             ("4000", 4000.0), ("0.5", 0.5)])
def test_depth_scales(text, scale):
    assert parse_depth_scale(text, 1000.0) == scale


@pytest.mark.parametrize("text", ["0", "-3", "inches", "nan", "inf", "1e-320", "1e-46", "1e9"])
def test_bad_depth_scales_are_refused(text):
    with pytest.raises(DepthnavError, match="--depth-scale .* must be units per metre"):
        parse_depth_scale(text, 1000.0)


PLUMB_BOB = (-0.12, 0.035, 0.0012, -0.0008, -0.004)


def _lens(x: np.ndarray, y: np.ndarray, d: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Brown-Conrady distortion written out term by term (k1, k2, p1, p2, k3)."""
    k1, k2, p1, p2, k3 = d
    r2 = x ** 2 + y ** 2
    radial = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
    return (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x ** 2),
            y * radial + p1 * (r2 + 2 * y ** 2) + 2 * p2 * x * y)


def _ideal(xd: np.ndarray, yd: np.ndarray, d: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The ideal coordinates a distorted pixel shows: Newton's method on the lens, numerically
    differentiated."""
    x, y = xd.copy(), yd.copy()
    h = 1e-7
    for _ in range(20):
        fx, fy = _lens(x, y, d)
        ex, ey = fx - xd, fy - yd
        ax, ay = _lens(x + h, y, d)
        bx, by = _lens(x, y + h, d)
        j11, j21, j12, j22 = (ax - fx) / h, (ay - fy) / h, (bx - fx) / h, (by - fy) / h
        det = j11 * j22 - j12 * j21
        x, y = x - (j22 * ex - j12 * ey) / det, y - (j11 * ey - j21 * ex) / det
    return x, y


def _scene(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Depth of a smooth surface along the ray with ideal coordinates (x, y), metres."""
    return (2.5 + 1.5 * x - 1.0 * y + 0.8 * x * y).astype(np.float32)


def test_a_distorted_frame_is_undistorted_while_resampling():
    camera = Intrinsics(560.0, 560.0, 322.3, 236.8, 640, 480, "plumb_bob", PLUMB_BOB)
    v, u = np.mgrid[0:480, 0:640].astype(np.float64)
    x, y = _ideal((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, PLUMB_BOB)
    frame = _scene(x, y)  # what the distorted camera records
    mapping = frame_map(camera, MODEL, "lens.bag")
    got = mapping.apply(frame, "lens.bag")
    mv, mu = np.mgrid[0:MODEL.height, 0:MODEL.width].astype(np.float64)
    want = _scene((mu - MODEL.cx) / MODEL.fx, (mv - MODEL.cy) / MODEL.fy)  # the model's rays
    # Nearest pixel: within half a source pixel of the ray, so within the surface's slope of it.
    assert not np.isnan(got).any() and np.abs(got - want).max() < 2.5 / 560
    pinhole = frame_map(Intrinsics(camera.fx, camera.fy, camera.cx, camera.cy, 640, 480), MODEL, "x").apply(frame, "x")
    assert np.nanmax(np.abs(pinhole - want)) > 10 * np.abs(got - want).max()  # left in, the lens bends the image
    xd, yd = _lens((mu - MODEL.cx) / MODEL.fx, (mv - MODEL.cy) / MODEL.fy, PLUMB_BOB)
    moved = np.hypot(camera.fx * (xd - (mu - MODEL.cx) / MODEL.fx), camera.fy * (yd - (mv - MODEL.cy) / MODEL.fy))
    assert mapping.notes == [f"undistorted the frames' plumb_bob lens distortion (D -0.12, 0.035, 0.0012, -0.0008, "
                             f"-0.004): it moves a ray by up to {moved.max():.1f} px within the model's view"]
    assert moved.max() > 5 and not mapping.warnings


def test_an_all_zero_distortion_is_a_pinhole_and_an_unknown_model_is_warned_about():
    plain = Intrinsics(615.0, 615.0, 319.5, 239.5, 640, 480, "plumb_bob", (0.0,) * 5)
    assert not frame_map(plain, MODEL, "x").notes
    odd = Intrinsics(615.0, 615.0, 319.5, 239.5, 640, 480, "kannala_brandt_9", (0.1, 0.0))
    warnings = frame_map(odd, MODEL, "x").warnings
    assert len(warnings) == 2 and "'kannala_brandt_9' is not one depthnav undoes" in warnings[1]


@pytest.mark.parametrize(("source", "pattern"), [
    (Intrinsics(615.0, 615.0, 1e9, 239.5, 640, 480), r"principal point \(1e\+09, 239.5\) lies outside its 640x480"),
    (Intrinsics(615.0, 615.0, 319.5, -3000.0, 640, 480), "principal point"),
    (Intrinsics(1e-6, 1e-6, 319.5, 239.5, 640, 480), r"fx 1e-06, fy 1e-06 give its 640x480 frames a field of view of "
                                                     r"180.0 x 180.0 deg, wider than the 170 deg"),
])
def test_a_source_camera_that_is_no_pinhole_camera_is_refused(source, pattern):
    # Not a field of view short by 214% of the model's, nor all of the model's rays on one pixel.
    with pytest.raises(DepthnavError, match=pattern):
        frame_map(source, MODEL, "x")


@pytest.mark.parametrize(("model", "d", "pattern"), [
    ("plumb_bob", (math.nan, 0.0, 0.0, 0.0, 0.0), r"D \(nan, 0.0, 0.0, 0.0, 0.0\) are not all finite numbers"),
    ("plumb_bob", (1e6, 0.0, 0.0, 0.0, 0.0), "sends 100% of the model's rays outside its frames"),
    ("plumb_bob", (1e308, 1e308, 0.0, 0.0, 1e308), "sends 100% of the model's rays outside its frames"),
    ("equidistant", (-5.0, 0.0, 0.0, 0.0), "folds the model's view over on itself"),
    ("rational_polynomial", (0.1, 0, 0, 0, 0, -1e6, 0, 0), "folds the model's view over on itself"),
])
def test_a_lens_distortion_that_is_no_lens_is_refused(model, d, pattern):
    import warnings

    lens = Intrinsics(615.0, 615.0, 319.5, 239.5, 640, 480, model, d)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy overflow warning on the way
        with pytest.raises(DepthnavError, match=pattern) as err:
            frame_map(lens, MODEL, "lens.bag")
    assert "--intrinsics fx,fy,cx,cy to read the frames as a pinhole camera's" in str(err.value)


def test_pixels_a_lens_pushes_out_of_the_frame_are_padded_with_a_warning():
    d = (0.3, 0.0, 0.0, 0.0, 0.0)  # pincushion: the model's corners land beyond a frame just as wide
    source = Intrinsics(2 * 138.565, 2 * 138.565, 139.5, 119.5, 280, 240, "plumb_bob", d)
    mapping = frame_map(source, MODEL, "lens.bag")
    mv, mu = np.mgrid[0:MODEL.height, 0:MODEL.width].astype(np.float64)
    xd, yd = _lens((mu - MODEL.cx) / MODEL.fx, (mv - MODEL.cy) / MODEL.fy, d)
    col, row = np.floor(source.cx + source.fx * xd + 0.5), np.floor(source.cy + source.fy * yd + 0.5)
    outside = int(((col < 0) | (col >= 280) | (row < 0) | (row >= 240)).sum())
    assert 0 < outside and int((~mapping.covered).sum()) == outside
    assert mapping.warnings == [f"lens.bag: its lens distortion leaves {outside} model pixels "
                                f"({100 * outside / MODEL.width / MODEL.height:.1f}%) outside its frames; they are "
                                "padded with no return"]
