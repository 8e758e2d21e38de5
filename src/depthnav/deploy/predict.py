"""`depthnav predict`: run an exported model on one depth image and rank the departure angles.

Inputs: a ``.npy`` depth image in metres, a 16-bit PNG in millimetres (0 = no return), or
``FILE.h5:INDEX`` from a depthnav dataset, of the size the model's camera gives. With a goal, the
paper's goal rules of :mod:`depthnav.goal` are applied too.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Any
from pathlib import Path

import numpy as np

from depthnav.config import GenerateConfig
from depthnav.config.noise import noise_label, resolve_noise
from depthnav.deploy.modelfile import LoadedModel, load_model
from depthnav.errors import DepthnavError
from depthnav.goal import gaussian_goal_bias, goal_direction, most_confident, parse_goal, to_goal_angles
from depthnav.noise import SensorNoise
from depthnav.paths import require_new_file

def read_depth(spec: str, image_size: tuple[int, int], world: GenerateConfig | None = None) -> np.ndarray:
    """The (H, W) float32 depth image in metres named by ``spec`` (.npy, 16-bit .png, FILE.h5:I)."""
    h, w = image_size
    if ".h5:" in spec or ".hdf5:" in spec:
        file, _, index_text = spec.rpartition(":")
        from depthnav.config import world_differences
        from depthnav.dataset import DEPTH, open_dataset, stored_config

        try:
            index = int(index_text)
        except ValueError:
            raise DepthnavError(f"{spec}: the index after ':' must be an integer") from None
        with open_dataset(Path(file)) as f:
            if world is not None:
                differ = world_differences(world, stored_config(f))
                if differ:
                    print(f"warning: {file} was generated for another world than the model "
                          f"({'; '.join(differ[:4])}); its prediction may mean little", file=sys.stderr)
            n = f[DEPTH].shape[0]
            if not 0 <= index < n:
                raise DepthnavError(f"{spec}: index {index} is out of range; {file} holds samples 0..{n - 1}")
            depth = f[DEPTH][index]
    else:
        path = Path(spec)
        if path.is_dir():
            raise DepthnavError(f"input {path} is a directory; give a .npy (metres), a 16-bit .png (millimetres) "
                                "or FILE.h5:INDEX")
        if not path.is_file():
            raise DepthnavError(f"input {path} does not exist; give a .npy (metres), a 16-bit .png "
                                "(millimetres) or FILE.h5:INDEX")
        if path.suffix == ".npy":
            try:
                depth = np.load(path, allow_pickle=False)
            except (ValueError, OSError, EOFError):
                raise DepthnavError(f"{path} is not a readable .npy array") from None
            if not np.issubdtype(depth.dtype, np.floating):
                raise DepthnavError(f"{path} holds {depth.dtype} values; a .npy input must be float "
                                    "depth in metres (use a 16-bit PNG for millimetres)")
        elif path.suffix == ".png":
            depth = _read_png_mm(path)
        else:
            raise DepthnavError(f"unsupported input {path}; give a .npy (metres), a 16-bit .png "
                                "(millimetres) or FILE.h5:INDEX")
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


def _read_png_mm(path: Path) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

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


@dataclass
class Prediction:
    """What `predict` found for one image."""

    model: str
    input: str
    head: str
    angles: np.ndarray
    confidence: np.ndarray | None
    """(A,) the head's per-angle confidence (None for regression)."""
    regressed_angle: float | None
    top: list[int]
    goal: tuple[float, float] | None = None
    to_goal: list[int] | None = None
    biased: np.ndarray | None = None
    biased_top: list[int] | None = None
    sigma: float = 0.0


def prediction_model(model_path: Path, top_k: int, goal: tuple[float, float] | None, sigma: float,
                     threads: int) -> LoadedModel:
    """The model for `predict`, after one-line checks of the options that go with it."""
    if top_k < 1:
        raise DepthnavError(f"--top-k must be at least 1; got {top_k}")
    if not 0 < sigma <= 2 * np.pi:
        raise DepthnavError(f"--sigma must be in (0, 2 pi] radians (the paper's goal bias is narrow, 0.3); got {sigma}")
    if not 1 <= threads <= 256:
        raise DepthnavError(f"--threads must be in 1..256; got {threads}")
    model = load_model(model_path, threads)
    if top_k > len(model.angles):
        raise DepthnavError(f"--top-k must be in 1..{len(model.angles)} (the model's angles); got {top_k}")
    if goal is not None and goal[0] == 0 and goal[1] == 0:
        raise DepthnavError("--goal 0,0 is the robot's own position; give a goal X,Y away from it")
    return model


def predict(model_path: Path, spec: str, top_k: int = 5, goal: tuple[float, float] | None = None,
            sigma: float = 0.3, threads: int = 1, noise: str = "none",
            noise_seed: int = 0) -> tuple[Prediction, np.ndarray, LoadedModel]:
    """Rank the angles of one image; returns the prediction, the depth image it was made on
    and the model. ``threads``: intra-op threads of the inference (1: a batch of one gains
    nothing from more, and a busy machine multiplies its latency). ``noise``: a noise setting
    applied to the input first (keyed by ``noise_seed``), to see what a real sensor would do."""
    setting = resolve_noise(noise, "--noise")
    model = prediction_model(model_path, top_k, goal, sigma, threads)
    camera = model.world.camera
    depth = read_depth(spec, (camera.height, camera.width), model.world)
    if setting.active:
        depth = SensorNoise(setting, camera, "predict/noise", noise_seed).image(depth, 0)
    return predict_depth(model, depth, spec, top_k, goal, sigma), depth, model


def predict_depth(model: LoadedModel, depth: np.ndarray, spec: str, top_k: int = 5,
                  goal: tuple[float, float] | None = None, sigma: float = 0.3, warn: bool = True) -> Prediction:
    """Rank the angles of the (H, W) depth image ``depth`` (metres, NaN = no return, the model's
    size) named ``spec`` in messages; ``warn``: say so on stderr when the image is almost empty
    or the goal lies far outside the model's angles."""
    camera = model.world.camera
    with np.errstate(invalid="ignore"):
        valid = float(np.mean((depth >= camera.min_range) & (depth <= camera.max_range)))
    if valid < 0.01 and warn:
        print(f"warning: {spec} has {100 * valid:.1f}% of its pixels in the sensor's range ({camera.min_range}-"
              f"{camera.max_range} m): the model sees an almost empty image; check the units (metres) and the input",
              file=sys.stderr)
    out = model.run(depth[None])[0]
    head, angles = model.meta["head"], model.angles
    if head == "regression":
        angle = float(out)
        nearest = int(np.argmin(np.abs(angles - angle)))
        return Prediction(str(model.path), spec, head, angles, None, angle, [nearest], goal)
    conf = np.asarray(out, dtype=np.float64)
    k = min(top_k, len(angles))
    pred = Prediction(str(model.path), spec, head, angles, conf, None, most_confident(conf, k), goal, sigma=sigma)
    if goal is not None:
        g = goal_direction(goal)
        if np.all(np.abs(angles - g) > 3 * sigma) and warn:
            print(f"warning: the goal's direction ({g:+.2f} rad) is more than 3 sigma ({3 * sigma:.2f} rad) from "
                  f"every angle of the model (|a| <= {np.abs(angles).max():.2f} rad): the Gaussian bias is near "
                  "zero for all of them and its ranking means little; turn towards the goal or raise --sigma",
                  file=sys.stderr)
        pred.to_goal = to_goal_angles(conf, angles, goal, k)
        pred.biased = gaussian_goal_bias(conf, angles, goal, sigma)
        pred.biased_top = most_confident(pred.biased, k)
    return pred


def format_prediction(p: Prediction) -> str:
    what = {"collision_free": "P(collision-free)", "best_angle": "P(best angle)"}.get(p.head, "")
    lines = [f"{p.model} ({p.head}) on {p.input}"]
    if p.head == "regression":
        lines.append(f"  regressed departure angle {p.regressed_angle:+.4f} rad "
                     f"(nearest grid angle {p.angles[p.top[0]]:+.3f})")
        if p.goal is not None:
            lines.append("  goal rules need per-angle confidences; the regression head has none")
        return "\n".join(lines)
    assert p.confidence is not None
    lines.append(f"  top {len(p.top)} angles by {what}:")
    lines += [f"    {r + 1}. {p.angles[i]:+.3f} rad  {p.confidence[i]:.3f}" for r, i in enumerate(p.top)]
    if p.goal is not None and p.to_goal is not None and p.biased is not None and p.biased_top is not None:
        g = goal_direction(p.goal)
        lines.append(f"  goal ({p.goal[0]:g}, {p.goal[1]:g}) m, direction {g:+.3f} rad")
        extra = [i for i in p.to_goal if i not in p.top]
        lines.append("  to-goal candidates: top " + str(len(p.top)) + (
            f" + {p.angles[extra[0]]:+.3f} rad (nearest the goal, {what} {p.confidence[extra[0]]:.3f})"
            if extra else " (the angle nearest the goal is already among them)"))
        lines.append(f"  Gaussian goal bias (sigma {p.sigma:g} rad), top {len(p.biased_top)}:")
        lines += [f"    {r + 1}. {p.angles[i]:+.3f} rad  biased {p.biased[i]:.3f}  raw {p.confidence[i]:.3f}"
                  for r, i in enumerate(p.biased_top)]
    return "\n".join(lines)


def run_predict(model_path: Path, spec: str, top_k: int, goal: str | None, sigma: float,
                png: Path | None, threads: int = 1, noise: str = "none", noise_seed: int = 0,
                recording: Any = None) -> str:
    """`depthnav predict`: the report to print, with the picture drawn to ``png`` when given
    (with noise, the clean input beside the noisy image the prediction was made on); a ROS bag
    goes to :func:`run_recording`."""
    from depthnav.deploy.recording import RecordingOptions, is_recording, run_recording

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
        from depthnav.deploy.draw import draw_prediction

        camera = model.world.camera
        clean = read_depth(spec, (camera.height, camera.width), model.world) if noise != "none" else None
        draw_prediction(prediction, depth, camera, png, clean, noise_label(noise))
        report += f"\ndrawn to {png}"
    return report
