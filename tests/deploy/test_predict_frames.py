"""`depthnav predict` on single frames of any camera: resampled as a recording's frames are (the
same predictions as a bag of the same frame), padded or refused by field of view, in other units
(TUM's 5000 a metre), range cut, checked against the model's training images; the pictures'
absolute colour scale; and what a prediction imports before its first frame."""

from __future__ import annotations

import math
import subprocess
import sys

import h5py
import numpy as np
import pytest
from PIL import Image

from conftest import assert_one_line_error, cli
from depthnav.config import CameraConfig
from depthnav.deploy import draw
from depthnav.deploy.frames import InputOptions, Intrinsics
from depthnav.deploy.predict import predict
from depthnav.deploy.prediction import Prediction
from depthnav.goal import gaussian_goal_bias
from model_files import with_ood, without_ood
from test_frames import D435, reference

MODEL = CameraConfig()


@pytest.fixture(scope="module")
def model(compact_runs, tmp_path_factory):
    """The session's compact collision-free TorchScript model, carrying no out-of-distribution reference."""
    return without_ood(compact_runs.model("collision_free"), tmp_path_factory.mktemp("m") / "plain.pt")


@pytest.fixture(scope="module")
def ood_model(compact_runs, tiny_dataset, tiny_val, tmp_path_factory):
    """The same model with a reference calibrated on the tiny files' images."""
    return with_ood(compact_runs.model("collision_free"), tmp_path_factory.mktemp("m") / "ood.pt", tiny_dataset,
                    tiny_val)


@pytest.fixture(scope="module")
def images(tiny_val):
    with h5py.File(tiny_val) as f:
        return f["depth"][:4].astype(np.float32)


def render(source: Intrinsics, image: np.ndarray, fill: float = 3.0) -> np.ndarray:
    """What camera ``source`` records of the scene the model camera saw as ``image``: each source
    pixel reads the model pixel on its ray (nearest), ``fill`` metres beyond the model's view."""
    v, u = np.mgrid[0:source.height, 0:source.width].astype(np.float64)
    col = np.floor(MODEL.cx + MODEL.fx * (u - source.cx) / source.fx + 0.5).astype(int)
    row = np.floor(MODEL.cy + MODEL.fy * (v - source.cy) / source.fy + 0.5).astype(int)
    inside = (col >= 0) & (col < MODEL.width) & (row >= 0) & (row < MODEL.height)
    out = np.full(u.shape, fill, np.float32)
    out[inside] = image[row[inside], col[inside]]
    return out


def _conf(model, path, **inputs) -> np.ndarray:
    return predict(model, str(path), inputs=InputOptions(**inputs) if inputs else None)[0].confidence


def test_a_d435_frame_is_resampled_padded_and_ranked_as_in_a_recording(tmp_path, model, images):
    frame = render(D435, images[1])
    npy = tmp_path / "d435.npy"
    np.save(npy, frame)
    proc = cli("predict", str(npy), "--model", str(model), "--intrinsics", "615,615,319.5,239.5")
    assert proc.returncode == 0, proc.stderr
    warnings = [line for line in proc.stderr.splitlines() if line.startswith("warning: ")]
    assert len(warnings) == 2 and "falls short of the model's at the top by 2.1 deg (4.5% of the model's 46.8" \
        in warnings[0] and "carries no training statistics" in warnings[1]
    assert "model call:" in proc.stdout
    want = tmp_path / "want.npy"
    np.save(want, reference(D435, frame))  # brute force, NaN where the D435 sees nothing
    got = _conf(model, npy, intrinsics="615,615,319.5,239.5")
    assert np.array_equal(got, _conf(model, want))
    from test_recording import _rows, write_bag

    bag = write_bag(tmp_path / "d435.bag", frame[None], fx=615.0, cx=319.5, cy=239.5)
    out = tmp_path / "f.csv"
    assert cli("predict", str(bag), "--model", str(model), "--csv", str(out)).returncode == 0
    row = _rows(out)[0]
    angles = predict(model, str(want))[0].angles
    assert [float(row[f"conf_{a:+.3f}"]) for a in angles] == pytest.approx(got, abs=1e-6)


@pytest.mark.parametrize(("intrinsics", "short"), [("300,305,159.5,119.5", 8), ("300,380,159.5,119.5", 25)])
def test_a_320x240_frame_short_vertically_is_padded_or_refused(tmp_path, model, images, intrinsics, short):
    fx, fy, cx, cy = (float(v) for v in intrinsics.split(","))
    source = Intrinsics(fx, fy, cx, cy, 320, 240)
    npy = tmp_path / "small.npy"
    np.save(npy, render(source, images[2]))
    model_v = 2 * math.degrees(math.atan(60 / MODEL.fy))
    theirs_v = 2 * math.degrees(math.atan(120 / fy))
    assert round(100 * (model_v - theirs_v) / model_v) == short
    proc = cli("predict", str(npy), "--model", str(model), "--intrinsics", intrinsics)
    if short < 15:
        assert proc.returncode == 0, proc.stderr
        assert "falls short of the model's at the top by" in proc.stderr and "left" not in proc.stderr
    else:
        assert_one_line_error(proc, f"falls short of the model's (53.6 x {model_v:.1f} deg) vertically by "
                                    f"{model_v - theirs_v:.1f} deg (25% of the model's")
        assert f"x {theirs_v:.1f} deg, horizontal x vertical; 320x240 px" in proc.stderr


def test_a_frame_of_another_size_needs_intrinsics(tmp_path, model):
    npy = tmp_path / "big.npy"
    np.save(npy, np.full((480, 640), 2.0, np.float32))
    assert_one_line_error(cli("predict", str(npy), "--model", str(model)),
                          "is 640x480 but the model takes 140x120 (width x height) depth images; give the frame's "
                          "camera with --intrinsics fx,fy,cx,cy")
    assert_one_line_error(cli("predict", str(npy), "--model", str(model), "--intrinsics", "615,615,319.5,239.5",
                              "--depth-scale", "furlongs"), "--depth-scale 'furlongs' must be units per metre")


def test_a_tum_png_reads_5000_units_a_metre(tmp_path, model, images):
    depth = images[0]
    units = np.where(np.isnan(depth), 0, np.round(depth * 5000)).astype(np.uint16)
    png, npy = tmp_path / "tum.png", tmp_path / "tum.npy"
    Image.fromarray(units).save(png)
    np.save(npy, np.where(units == 0, np.nan, units / 5000.0).astype(np.float32))
    tum = _conf(model, png, depth_scale="tum")
    assert np.array_equal(tum, _conf(model, npy)) and np.array_equal(tum, _conf(model, png, depth_scale="5000"))
    assert not np.allclose(_conf(model, png), tum, atol=1e-3)  # read as millimetres it is 5x too far
    ints = tmp_path / "tum_int.npy"
    np.save(ints, units.astype(np.int32))
    assert np.array_equal(_conf(model, ints, depth_scale="tum"), tum)
    assert_one_line_error(cli("predict", str(ints), "--model", str(model)), "integers with their units given by "
                                                                            "--depth-scale")


def test_frames_too_large_to_be_a_depth_cameras_are_refused_from_their_header(tmp_path, model, monkeypatch):
    from depthnav.deploy import predict as predict_module

    png, npy = tmp_path / "big.png", tmp_path / "big.npy"
    Image.fromarray(np.full((480, 640), 2000, np.uint16)).save(png)
    np.save(npy, np.full((480, 640), 2.0, np.float32))
    monkeypatch.setattr(predict_module, "MAX_FRAME_PIXELS", 100_000)
    args = ("--model", str(model), "--intrinsics", "615,615,319.5,239.5")
    assert_one_line_error(cli("predict", str(png), *args), "big.png is 640x480 pixels, more than the 100,000 a depth "
                                                          "frame may have; downsample it first")
    assert_one_line_error(cli("predict", str(npy), *args), "big.npy holds an array of shape (480, 640), more than")
    # PIL refuses a still larger image as it opens it, and warns (on stderr) about a smaller one.
    monkeypatch.setattr(predict_module, "MAX_FRAME_PIXELS", 10_000_000)
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 100_000)
    assert_one_line_error(cli("predict", str(png), *args), "big.png is over 200,000 pixels, more than the 10,000,000")
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 200_000)
    proc = cli("predict", str(png), *args)
    assert proc.returncode == 0 and "DecompressionBomb" not in proc.stderr, proc.stderr


def test_empty_and_forged_arrays_are_one_line_errors(tmp_path, model):
    from numpy.lib import format as npy_format

    empty, forged = tmp_path / "empty.npy", tmp_path / "forged.npy"
    np.save(empty, np.zeros((0, 0), np.float32))
    with open(forged, "wb") as fh:  # a header that claims 40 GB, and 1 kB of data
        npy_format.write_array_header_1_0(fh, {"descr": "<f4", "fortran_order": False, "shape": (100000, 100000)})
        fh.write(bytes(1000))
    assert_one_line_error(cli("predict", str(empty), "--model", str(model)), "is an empty array of shape (0, 0)")
    assert_one_line_error(cli("predict", str(forged), "--model", str(model)), "forged.npy is not a readable .npy array")


def test_returns_beyond_the_range_are_cut_on_a_single_frame(tmp_path, model, images):
    depth = images[3].copy()
    rng = np.random.default_rng(0)
    far, near = rng.random(depth.shape) < 0.2, rng.random(depth.shape) < 0.05
    raw = depth.copy()
    raw[far], raw[near] = 7.5, 0.2  # beyond max_range, nearer than min_range
    cut = depth.copy()
    cut[far | near] = np.nan
    a, b = tmp_path / "raw.npy", tmp_path / "cut.npy"
    np.save(a, raw)
    np.save(b, cut)
    assert np.array_equal(_conf(model, a), _conf(model, b))
    seen = predict(model, str(a))[1]
    assert np.array_equal(np.isnan(seen), np.isnan(cut))


def test_a_frame_unlike_training_is_warned_about(tmp_path, ood_model, model, images):
    usual, odd = tmp_path / "usual.npy", tmp_path / "odd.npy"
    np.save(usual, images[0])
    np.save(odd, np.full((MODEL.height, MODEL.width), 0.45, np.float32))  # a wall filling the view
    proc = cli("predict", str(usual), "--model", str(ood_model))
    assert proc.returncode == 0 and "warning" not in proc.stderr, proc.stderr
    proc = cli("predict", str(odd), "--model", str(ood_model))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"warning: {odd} is unlike the model's training images (rows ")
    assert "nearer than in training" in lines[0]
    assert lines[0].endswith("its prediction may mean little: check the camera's mount, tilt and units, or train "
                             "a model for this camera (README \"Your own robot\")")
    proc = cli("predict", str(odd), "--model", str(model))
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "carries no training statistics for the out-of-distribution check" in lines[0]
    assert "re-export it with this depthnav" in lines[0]


def test_fans_use_the_absolute_colour_scale(tmp_path, monkeypatch, images):
    angles = np.linspace(-0.4, 0.4, 51)
    conf = np.linspace(0.1, 0.6, 51)
    goal = (4.0, -3.0)
    biased = gaussian_goal_bias(conf, angles, goal, 0.3)
    p = Prediction("m", "x", "collision_free", angles, conf, None, [50], goal, [50], biased,
                   [int(np.argmax(biased))], 0.3)
    panels = draw.fan_panels(p)
    assert [values is conf or np.array_equal(values, biased) for _, values, _ in panels] == [True, True]
    assert biased.max() < 0.3 and "unscaled" in panels[1][0]  # drawn as it is, not stretched to 1
    import matplotlib

    assert np.array_equal(draw.fan_colours(biased), matplotlib.colormaps["RdYlGn"](biased))
    drawn = []
    real = draw.fan_colours
    monkeypatch.setattr(draw, "fan_colours", lambda values: drawn.append(np.array(values)) or real(values))
    draw.draw_prediction(p, images[0], MODEL, tmp_path / "p.png")
    assert len(drawn) == 2 and np.array_equal(drawn[0], conf) and np.array_equal(drawn[1], biased)


IMPORTS = """
import sys
from depthnav.cli import main
sys.argv = ["depthnav", "predict", sys.argv[1], "--model", sys.argv[2]]
try:
    main()
except SystemExit as exc:
    assert not exc.code, exc.code
heavy = ("torch", "torchvision", "onnx", "matplotlib", "rosbags", "imageio")
print(" ".join(m for m in heavy if m in sys.modules) or "none")
"""


@pytest.fixture(scope="module")
def onnx_model(compact_runs, tiny_val, tmp_path_factory):
    pytest.importorskip("onnxruntime")
    from depthnav.deploy.export import export

    out = tmp_path_factory.mktemp("onnx") / "cf.onnx"
    export(compact_runs.checkpoint("collision_free"), out, "onnx", tiny_val)
    return out


def test_a_prediction_imports_only_its_runtime(tmp_path, onnx_model, model, images):
    npy = tmp_path / "d.npy"
    np.save(npy, images[0])
    for path, loaded in ((onnx_model, "none"), (model, "torch")):
        proc = subprocess.run([sys.executable, "-c", IMPORTS, str(npy), str(path)], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        assert "top 5 angles" in proc.stdout and proc.stdout.strip().splitlines()[-1] == loaded


def test_an_unreadable_ood_entry_checks_nothing_and_says_so():
    from depthnav.deploy.ood_check import FrameChecker

    checker = FrameChecker({"ood": {"version": 99}, "image_size": [120, 140]}, "m.pt")
    assert checker.reference is None and checker.check(np.zeros((120, 140), np.float32)) is None
    assert "m.pt's training statistics for the out-of-distribution check are unreadable" in checker.missing


def test_only_a_collision_free_head_counts_free_angles():
    conf = np.array([0.2, 0.5, 0.49999, 0.9])
    p = Prediction("m", "x", "collision_free", np.linspace(-0.1, 0.1, 4), conf, None, [3])
    assert p.n_free() == 2
    p.head = "best_angle"
    assert p.n_free() is None
