"""`depthnav predict`: run an exported model on one depth image and rank the departure angles.

Inputs: a ``.npy`` depth image (float metres; ``--depth-scale`` for other units, and for integer
arrays), a 16-bit PNG (millimetres, 0 = no return; ``--depth-scale tum`` for the TUM RGB-D
benchmark's 5000 a metre), or ``FILE.h5:INDEX`` from a depthnav dataset. A frame of another size
than the model's needs its camera, ``--intrinsics fx,fy,cx,cy``; every frame then takes the one
path of :mod:`depthnav.deploy.frames` (resampled along the same rays, padded where its field of
view falls a little short, range cut) and the out-of-distribution check of
:mod:`depthnav.deploy.ood_check`. With a goal, the paper's goal rules of :mod:`depthnav.goal`
are applied too. A recording (a ROS bag) goes to :mod:`depthnav.deploy.recording`; the ranking
itself is :mod:`depthnav.deploy.prediction`.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

from depthnav.config import CameraConfig, GenerateConfig, embodiment_differences
from depthnav.config.noise import noise_label, resolve_noise
from depthnav.config.noise import noise_seed as checked_noise_seed
from depthnav.dataset import DEPTH, open_dataset, stored_config
from depthnav.deploy.bag import is_recording
from depthnav.deploy.draw import draw_prediction
from depthnav.deploy.frames import DEPTH_SCALES, FrameMap, InputOptions, frame_map, parse_depth_scale, \
    parse_intrinsics, source_for
from depthnav.deploy.modelfile import LoadedModel
from depthnav.deploy.ood_check import FrameChecker
from depthnav.deploy.prediction import Prediction, format_prediction, predict_depth, prediction_model
from depthnav.deploy.recording import RecordingOptions, run_recording
from depthnav.errors import DepthnavError
from depthnav.goal import parse_goal
from depthnav.noise import SensorNoise
from depthnav.paths import require_input_file, require_new_file

INPUTS = "give a .npy (metres), a 16-bit .png (millimetres) or FILE.h5:INDEX"
"""The remedy of a one-image input that cannot be read."""
MAX_FRAME_PIXELS = 8192 * 8192
"""Largest .npy or PNG frame read, pixels (a depth camera gives about 1 million): one that claims
more is refused from its header, before it is read."""


def read_depth(spec: str, image_size: tuple[int, int] | None = None, embodiment: GenerateConfig | None = None,
               depth_scale: str | None = None) -> np.ndarray:
    """The (H, W) float32 depth image in metres named by ``spec`` (.npy, 16-bit .png, FILE.h5:I),
    at its own size, NaN = no return; ``depth_scale``: its units per metre (``--depth-scale``).
    With ``image_size`` (H, W), another size is a one-line error; with ``embodiment`` (the
    model's), a dataset generated for another embodiment (robot, camera, trajectories, labels) is
    warned about."""
    if ".h5:" in spec or ".hdf5:" in spec:
        if depth_scale is not None:
            raise DepthnavError("--depth-scale is for a .png or .npy frame; a depthnav dataset holds metres")
        depth = _read_dataset_image(spec, embodiment)
    else:
        depth = _read_image_file(spec, depth_scale)
    depth = np.asarray(depth, dtype=np.float32)
    if depth.ndim == 3 and depth.shape[0] == 1:
        depth = depth[0]
    if depth.ndim != 2:
        raise DepthnavError(f"input {spec} is a {depth.ndim}-d array of shape {depth.shape}; a depth image is 2-d "
                            "(height, width)")
    if depth.size == 0:
        raise DepthnavError(f"input {spec} is an empty array of shape {depth.shape}; give a depth image")
    with np.errstate(invalid="ignore"):
        bad = np.isinf(depth) | (depth < 0)
    if bad.any():
        raise DepthnavError(f"input {spec} holds {int(bad.sum())} negative or infinite depths; give metres "
                            ">= 0 with NaN (or 0 mm in a PNG) where the sensor returns nothing")
    if image_size is not None and depth.shape != tuple(image_size):
        raise DepthnavError(f"input {spec} is {depth.shape[1]}x{depth.shape[0]}, not {image_size[1]}x{image_size[0]}")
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


def _read_image_file(spec: str, depth_scale: str | None) -> np.ndarray:
    """The depth image of a ``.npy`` file (float metres by default) or a 16-bit PNG
    (millimetres by default), in metres; 0 in an integer image is no return."""
    path = require_input_file(Path(spec), "input", INPUTS)
    if path.suffix == ".npy":
        try:
            values = np.load(path, mmap_mode="r", allow_pickle=False)  # its header first: the size is checked
        except (ValueError, OSError, EOFError):
            raise DepthnavError(f"{path} is not a readable .npy array") from None
        if values.size > MAX_FRAME_PIXELS:
            raise DepthnavError(f"{path} holds an array of shape {values.shape}, more than the {MAX_FRAME_PIXELS:,} "
                                "pixels a depth frame may have; give one frame (height, width)")
        values = np.array(values)
        if np.issubdtype(values.dtype, np.floating):
            return values.astype(np.float32) / np.float32(parse_depth_scale(depth_scale, DEPTH_SCALES["m"]))
        if not np.issubdtype(values.dtype, np.integer) or depth_scale is None:
            raise DepthnavError(f"{path} holds {values.dtype} values; a .npy input must be float depth in metres, "
                                "or integers with their units given by --depth-scale (mm, tum or units per metre)")
        return _integer_depth(values, parse_depth_scale(depth_scale, DEPTH_SCALES["mm"]))
    if path.suffix == ".png":
        return _integer_depth(_read_png16(path), parse_depth_scale(depth_scale, DEPTH_SCALES["mm"]))
    raise DepthnavError(f"unsupported input {path}; {INPUTS}")


def _integer_depth(values: np.ndarray, scale: float) -> np.ndarray:
    """Integer depth of ``scale`` units per metre as float32 metres, 0 -> NaN (no return); divided
    in float64 a buffer at a time, so a large frame never has a whole float64 copy."""
    depth = np.empty(values.shape, np.float32)
    np.divide(values, np.float64(scale), out=depth, casting="unsafe")
    depth[values == 0] = np.nan
    return depth


def _read_png16(path: Path) -> np.ndarray:
    """The pixels of a 16-bit greyscale PNG."""
    from PIL import Image, UnidentifiedImageError

    size: tuple[int, int] | None = None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)  # the size is checked here
            with Image.open(path) as img:
                mode, size = img.mode, img.size
                pixels = np.asarray(img) if size[0] * size[1] <= MAX_FRAME_PIXELS else None
    except Image.DecompressionBombError:  # PIL refuses a still larger one as it opens it
        pixels = None
    except (UnidentifiedImageError, OSError):
        raise DepthnavError(f"{path} is not a readable PNG image") from None
    if pixels is None:
        what = f"{size[0]}x{size[1]} pixels" if size else f"over {2 * Image.MAX_IMAGE_PIXELS:,} pixels"
        raise DepthnavError(f"{path} is {what}, more than the {MAX_FRAME_PIXELS:,} a depth frame may have; "
                            "downsample it first (a depth camera gives about 1 million)")
    if pixels.dtype != np.uint16 and mode not in ("I;16", "I;16B", "I"):
        raise DepthnavError(f"{path} is an {mode} PNG, not 16-bit; depth PNGs hold millimetres "
                            "(or --depth-scale units) in 16-bit greyscale")
    if pixels.ndim != 2:
        raise DepthnavError(f"{path} has {pixels.shape[2]} channels; depth PNGs are single-channel 16-bit")
    return pixels


def model_frame(spec: str, camera: CameraConfig, inputs: InputOptions | None = None,
                embodiment: GenerateConfig | None = None) -> tuple[np.ndarray, FrameMap]:
    """The input ``spec`` as the model sees it, (camera.height, camera.width) float32 metres
    (resampled from ``--intrinsics`` when its size differs, padded, range cut), and the mapping
    it went through (whose warnings are for stderr)."""
    inputs = inputs or InputOptions()
    raw = read_depth(spec, None, embodiment, inputs.depth_scale)
    given = parse_intrinsics(inputs.intrinsics) if inputs.intrinsics is not None else None
    mapping = frame_map(source_for(raw.shape, given, camera, spec), camera, spec)
    return mapping.apply(raw, spec), mapping


def predict(model_path: Path, spec: str, top_k: int = 5, goal: tuple[float, float] | None = None,
            sigma: float = 0.3, threads: int = 1, noise: str = "none", noise_seed: int = 0,
            inputs: InputOptions | None = None) -> tuple[Prediction, np.ndarray, LoadedModel]:
    """Rank the angles of one image; returns the prediction, the depth image it was made on
    and the model; warnings (field of view, the out-of-distribution check) go to stderr.
    ``threads``: intra-op threads of the inference (1: a batch of one gains nothing from more,
    and a busy machine multiplies its latency). ``noise``: a noise setting applied to the input
    first (keyed by ``noise_seed``), to see what a real sensor would do."""
    setting = resolve_noise(noise, "--noise")
    model = prediction_model(model_path, top_k, goal, sigma, threads)
    camera = model.embodiment.camera
    depth, mapping = model_frame(spec, camera, inputs, model.embodiment)
    if setting.active:
        depth = SensorNoise(setting, camera, "predict/noise", noise_seed).image(depth, 0)
    checker = FrameChecker(model.meta, model_path)
    for line in mapping.warnings + [checker.missing or checker.image_warning(spec, checker.check(depth)) or ""]:
        if line:
            print(f"warning: {line}", file=sys.stderr)
    return predict_depth(model, depth, spec, top_k, goal, sigma), depth, model


def run(model_path: Path, spec: str, top_k: int, goal: str | None, sigma: float,
        png: Path | None, threads: int = 1, noise: str = "none", noise_seed: int | None = None,
        recording: RecordingOptions | None = None, inputs: InputOptions | None = None) -> str:
    """`depthnav predict`: the report to print, with the picture drawn to ``png`` when given
    (with noise, the clean input beside the noisy image the prediction was made on); a ROS bag
    goes to :func:`depthnav.deploy.recording.run_recording`."""
    seed = checked_noise_seed(noise_seed, noise)
    inputs = inputs or InputOptions()
    if is_recording(spec):
        if noise != "none":
            raise DepthnavError("--noise adds simulated noise to clean images; a recording already has a real sensor's")
        return run_recording(model_path, spec, top_k, goal, sigma, threads, png, recording or RecordingOptions(),
                             inputs)
    if recording is not None and recording.given():
        raise DepthnavError("--topic, --csv and --video are for a recording (a ROS .bag, .db3 or .mcap); "
                            f"{spec} is one image")
    if png is not None:
        files = (model_path, *([Path(spec)] if Path(spec).is_file() else []))
        require_new_file(png, "--png", (".png",), files)
    prediction, depth, model = predict(model_path, spec, top_k, parse_goal(goal) if goal is not None else None, sigma,
                                       threads, noise, seed, inputs)
    report = format_prediction(prediction)
    report += (f"\n  model call: {1000 * prediction.model_seconds:.2f} ms (the first call of this process, "
               f"{threads} intra-op thread{'s' if threads > 1 else ''})")
    if noise != "none":
        report += f"\npredicted on a noisy copy of the input ({noise_label(noise)}, noise seed {seed})"
    if png is not None:
        camera = model.embodiment.camera
        clean = model_frame(spec, camera, inputs)[0] if noise != "none" else None
        draw_prediction(prediction, depth, camera, png, clean, noise_label(noise))
        report += f"\ndrawn to {png}"
    return report
