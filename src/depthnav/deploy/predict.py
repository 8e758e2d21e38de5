"""`depthnav predict`: run an exported model on one depth image and rank the departure angles.

Inputs: a ``.npy`` depth image in metres, a 16-bit PNG in millimetres (0 = no return), or
``FILE.h5:INDEX`` from a depthnav dataset. Goal rules (the paper's), with the goal (x, y) in the
robot frame, metres, and its direction g = atan2(y, x):
- to-goal: the model's top k plus the grid angle nearest g;
- Gaussian goal bias: confidence x exp(-(a - g)^2 / (2 sigma^2)), then the top k.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from depthnav.errors import DepthnavError

META_FILE = "depthnav.json"


@dataclass
class LoadedModel:
    """An exported model and its metadata, callable on (B, H, W) float32 numpy depth."""

    path: Path | None
    """The file it came from (None for an in-memory model, as in the benchmarks)."""
    meta: dict[str, Any]
    run: Callable[[np.ndarray], np.ndarray]

    @property
    def angles(self) -> np.ndarray:
        return np.asarray(self.meta["angles"])


def load_model(path: Path) -> LoadedModel:
    """Load a file written by `depthnav export` (any format), or raise a one-line error."""
    path = Path(path)
    if not path.is_file():
        raise DepthnavError(f"model file {path} does not exist; write one with `depthnav export`")
    not_ours = DepthnavError(f"{path} is not a depthnav model file; give one written by `depthnav export`")
    try:
        if path.suffix == ".onnx":
            return _load_onnx(path, not_ours)
        import torch

        extra = {META_FILE: ""}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            if path.suffix == ".pt2":
                module = torch.export.load(str(path), extra_files=extra).module()
            else:
                module = torch.jit.load(str(path), _extra_files=extra)
    except DepthnavError:
        raise
    except Exception:
        raise not_ours from None
    meta = _parse_meta(extra[META_FILE], not_ours)

    def run(depth: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return module(torch.from_numpy(np.ascontiguousarray(depth, dtype=np.float32))).numpy()

    return LoadedModel(path, meta, run)


def _load_onnx(path: Path, not_ours: DepthnavError) -> LoadedModel:
    try:
        import onnx
        import onnxruntime as ort
    except ImportError:
        raise DepthnavError("ONNX models need onnx and onnxruntime; pip install 'depthnav[onnx]'") from None
    try:
        props = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
        session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    except Exception:
        raise not_ours from None
    meta = _parse_meta(props.get(META_FILE, ""), not_ours)
    name = session.get_inputs()[0].name
    return LoadedModel(path, meta, lambda d: session.run(None, {name: np.ascontiguousarray(d, np.float32)})[0])


def _parse_meta(text: str, not_ours: DepthnavError) -> dict[str, Any]:
    try:
        meta = json.loads(text)
    except ValueError:
        raise not_ours from None
    if not isinstance(meta, dict) or meta.get("format") != "depthnav.model":
        raise not_ours
    return meta


def read_depth(spec: str, image_size: tuple[int, int]) -> np.ndarray:
    """The (H, W) float32 depth image in metres named by ``spec`` (.npy, 16-bit .png, FILE.h5:I)."""
    h, w = image_size
    if ".h5:" in spec or ".hdf5:" in spec:
        file, _, index_text = spec.rpartition(":")
        from depthnav.dataset import DEPTH, open_dataset

        try:
            index = int(index_text)
        except ValueError:
            raise DepthnavError(f"{spec}: the index after ':' must be an integer") from None
        with open_dataset(Path(file)) as f:
            n = f[DEPTH].shape[0]
            if not 0 <= index < n:
                raise DepthnavError(f"{spec}: index {index} is out of range; {file} holds samples 0..{n - 1}")
            depth = f[DEPTH][index]
    else:
        path = Path(spec)
        if not path.is_file():
            raise DepthnavError(f"input {path} does not exist; give a .npy (metres), a 16-bit .png "
                                "(millimetres) or FILE.h5:INDEX")
        if path.suffix == ".npy":
            try:
                depth = np.load(path, allow_pickle=False)
            except (ValueError, OSError):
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


def goal_direction(goal: tuple[float, float]) -> float:
    """Direction of the goal from the robot, radians."""
    return math.atan2(goal[1], goal[0])


def to_goal_angles(confidence: np.ndarray, angles: np.ndarray, goal: tuple[float, float], k: int) -> list[int]:
    """The top k angle indices plus the index nearest the goal direction (if not already in)."""
    top = list(np.argsort(-confidence, kind="stable")[:k])
    nearest = int(np.argmin(np.abs(angles - goal_direction(goal))))
    return top + ([nearest] if nearest not in top else [])


def gaussian_goal_bias(confidence: np.ndarray, angles: np.ndarray, goal: tuple[float, float],
                       sigma: float) -> np.ndarray:
    """Confidences weighted by a Gaussian (std ``sigma`` radians) centred on the goal direction."""
    return confidence * np.exp(-((angles - goal_direction(goal)) ** 2) / (2.0 * sigma * sigma))


def parse_goal(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise DepthnavError(f"--goal {text!r} must be X,Y in metres in the robot frame, e.g. --goal 8,1.5") from None
    return x, y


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


def predict(model_path: Path, spec: str, top_k: int = 5, goal: tuple[float, float] | None = None,
            sigma: float = 0.3) -> tuple[Prediction, np.ndarray, LoadedModel]:
    """Rank the angles of one image; returns the prediction, the depth image and the model."""
    if top_k < 1:
        raise DepthnavError(f"--top-k must be at least 1; got {top_k}")
    if sigma <= 0:
        raise DepthnavError(f"--sigma must be positive (radians); got {sigma}")
    model = load_model(model_path)
    h, w = model.meta["image_size"]
    depth = read_depth(spec, (h, w))
    out = model.run(depth[None])[0]
    head, angles = model.meta["head"], model.angles
    if head == "regression":
        angle = float(out)
        nearest = int(np.argmin(np.abs(angles - angle)))
        return Prediction(str(model_path), spec, head, angles, None, angle, [nearest], goal), depth, model
    conf = np.asarray(out, dtype=np.float64)
    k = min(top_k, len(angles))
    pred = Prediction(str(model_path), spec, head, angles, conf, None,
                      list(np.argsort(-conf, kind="stable")[:k]), goal, sigma=sigma)
    if goal is not None:
        pred.to_goal = to_goal_angles(conf, angles, goal, k)
        pred.biased = gaussian_goal_bias(conf, angles, goal, sigma)
        pred.biased_top = list(np.argsort(-pred.biased, kind="stable")[:k])
    return pred, depth, model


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
