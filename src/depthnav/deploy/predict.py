"""`depthnav predict`: run an exported model on one depth image and rank the departure angles.

Inputs: a ``.npy`` depth image in metres, a 16-bit PNG in millimetres (0 = no return), or
``FILE.h5:INDEX`` from a depthnav dataset, of the size the model's camera gives. With a goal, the
paper's goal rules of :mod:`depthnav.goal` are applied too. A recording (a ROS bag) goes to
:mod:`depthnav.deploy.recording`; the ranking itself is :mod:`depthnav.deploy.prediction`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from depthnav.config import GenerateConfig, embodiment_differences
from depthnav.config.noise import noise_label, resolve_noise
from depthnav.dataset import DEPTH, open_dataset, stored_config
from depthnav.deploy.draw import draw_prediction
from depthnav.deploy.modelfile import LoadedModel
from depthnav.deploy.prediction import Prediction, format_prediction, predict_depth, prediction_model
from depthnav.deploy.recording import RecordingOptions, is_recording, run_recording
from depthnav.errors import DepthnavError
from depthnav.goal import parse_goal
from depthnav.noise import SensorNoise
from depthnav.paths import require_input_file, require_new_file

INPUTS = "give a .npy (metres), a 16-bit .png (millimetres) or FILE.h5:INDEX"
"""The remedy of a one-image input that cannot be read."""


def read_depth(spec: str, image_size: tuple[int, int], embodiment: GenerateConfig | None = None) -> np.ndarray:
    """The (H, W) float32 depth image in metres named by ``spec`` (.npy, 16-bit .png, FILE.h5:I),
    checked against the model's ``image_size`` (H, W); with ``embodiment`` (the model's), a
    dataset generated for another embodiment (robot, camera, trajectories, labels) is warned about."""
    h, w = image_size
    if ".h5:" in spec or ".hdf5:" in spec:
        depth = _read_dataset_image(spec, embodiment)
    else:
        depth = _read_image_file(spec)
    depth = np.asarray(depth, dtype=np.float32)
    if depth.ndim == 3 and depth.shape[0] == 1:
        depth = depth[0]
    with np.errstate(invalid="ignore"):
        bad = np.isinf(depth) | (depth < 0)
    if bad.any():
        raise DepthnavError(f"input {spec} holds {int(bad.sum())} negative or infinite depths; give metres "
                            ">= 0 with NaN (or 0 mm in a PNG) where the sensor returns nothing")
    if depth.shape != (h, w):
        raise DepthnavError(f"input {spec} is {'x'.join(map(str, depth.shape[::-1]))} but the model "
                            f"takes {w}x{h} (width x height) depth images")
    return depth


def _read_dataset_image(spec: str, embodiment: GenerateConfig | None) -> np.ndarray:
    """The depth image of ``FILE.h5:INDEX``, metres."""
    file, _, index_text = spec.rpartition(":")
    try:
        index = int(index_text)
    except ValueError:
        raise DepthnavError(f"{spec}: the index after ':' must be an integer") from None
    with open_dataset(Path(file)) as f:
        if embodiment is not None:
            differ = embodiment_differences(embodiment, stored_config(f))
            if differ:
                print(f"warning: {file} was generated for another embodiment than the model "
                      f"({'; '.join(differ[:4])}); its prediction may mean little", file=sys.stderr)
        n = f[DEPTH].shape[0]
        if not 0 <= index < n:
            raise DepthnavError(f"{spec}: index {index} is out of range; {file} holds samples 0..{n - 1}")
        return f[DEPTH][index]


def _read_image_file(spec: str) -> np.ndarray:
    """The depth image of a ``.npy`` file (metres) or a 16-bit PNG (millimetres), in metres."""
    path = require_input_file(Path(spec), "input", INPUTS)
    if path.suffix == ".npy":
        try:
            depth = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError):
            raise DepthnavError(f"{path} is not a readable .npy array") from None
        if not np.issubdtype(depth.dtype, np.floating):
            raise DepthnavError(f"{path} holds {depth.dtype} values; a .npy input must be float "
                                "depth in metres (use a 16-bit PNG for millimetres)")
        return depth
    if path.suffix == ".png":
        return _read_png_mm(path)
    raise DepthnavError(f"unsupported input {path}; {INPUTS}")


def _read_png_mm(path: Path) -> np.ndarray:
    """A 16-bit greyscale PNG of millimetres as (H, W) float32 metres, 0 mm -> NaN (no return)."""
    try:
        with Image.open(path) as img:
            mode = img.mode
            pixels = np.asarray(img)
    except (UnidentifiedImageError, OSError):
        raise DepthnavError(f"{path} is not a readable PNG image") from None
    if pixels.dtype != np.uint16 and mode not in ("I;16", "I;16B", "I"):
        raise DepthnavError(f"{path} is an {mode} PNG, not 16-bit; depth PNGs hold millimetres "
                            "in 16-bit greyscale")
    if pixels.ndim != 2:
        raise DepthnavError(f"{path} has {pixels.shape[2]} channels; depth PNGs are single-channel 16-bit")
    depth = pixels.astype(np.float32) / 1000.0
    depth[pixels == 0] = np.nan  # 0 mm: no return
    return depth


def predict(model_path: Path, spec: str, top_k: int = 5, goal: tuple[float, float] | None = None,
            sigma: float = 0.3, threads: int = 1, noise: str = "none",
            noise_seed: int = 0) -> tuple[Prediction, np.ndarray, LoadedModel]:
    """Rank the angles of one image; returns the prediction, the depth image it was made on
    and the model. ``threads``: intra-op threads of the inference (1: a batch of one gains
    nothing from more, and a busy machine multiplies its latency). ``noise``: a noise setting
    applied to the input first (keyed by ``noise_seed``), to see what a real sensor would do."""
    setting = resolve_noise(noise, "--noise")
    model = prediction_model(model_path, top_k, goal, sigma, threads)
    camera = model.embodiment.camera
    depth = read_depth(spec, (camera.height, camera.width), model.embodiment)
    if setting.active:
        depth = SensorNoise(setting, camera, "predict/noise", noise_seed).image(depth, 0)
    return predict_depth(model, depth, spec, top_k, goal, sigma), depth, model


def run(model_path: Path, spec: str, top_k: int, goal: str | None, sigma: float,
        png: Path | None, threads: int = 1, noise: str = "none", noise_seed: int = 0,
        recording: RecordingOptions | None = None) -> str:
    """`depthnav predict`: the report to print, with the picture drawn to ``png`` when given
    (with noise, the clean input beside the noisy image the prediction was made on); a ROS bag
    goes to :func:`depthnav.deploy.recording.run_recording`."""
    if is_recording(spec):
        if noise != "none":
            raise DepthnavError("--noise adds simulated noise to clean images; a recording already has a real sensor's")
        return run_recording(model_path, spec, top_k, goal, sigma, threads, png, recording or RecordingOptions())
    if recording is not None and recording.given():
        raise DepthnavError("--topic, --intrinsics, --csv and --video are for a recording (a ROS .bag, .db3 or "
                            f".mcap); {spec} is one image")
    if png is not None:
        inputs = (model_path, *([Path(spec)] if Path(spec).is_file() else []))
        require_new_file(png, "--png", (".png",), inputs)
    prediction, depth, model = predict(model_path, spec, top_k, parse_goal(goal) if goal is not None else None, sigma,
                                       threads, noise, noise_seed)
    report = format_prediction(prediction)
    if noise != "none":
        report += f"\npredicted on a noisy copy of the input ({noise_label(noise)}, noise seed {noise_seed})"
    if png is not None:
        camera = model.embodiment.camera
        clean = read_depth(spec, (camera.height, camera.width), model.embodiment) if noise != "none" else None
        draw_prediction(prediction, depth, camera, png, clean, noise_label(noise))
        report += f"\ndrawn to {png}"
    return report
