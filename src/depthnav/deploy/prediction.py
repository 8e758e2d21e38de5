"""One image's prediction: the ranked departure angles an exported model gives a depth image,
with the paper's goal rules (:mod:`depthnav.goal`) applied when a goal is given, and its report.

Shared by `depthnav predict` on one image (:mod:`depthnav.deploy.predict`) and on every frame of
a recording (:mod:`depthnav.deploy.recording`), and drawn by :mod:`depthnav.deploy.draw`.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from depthnav.config import CameraConfig
from depthnav.deploy.modelfile import LoadedModel, load_model
from depthnav.errors import DepthnavError
from depthnav.goal import gaussian_goal_bias, goal_direction, most_confident, to_goal_angles

FREE_PROBABILITY = 0.5
"""A collision_free head's angle is predicted free when its confidence is at least this: the
decision the training metrics score (:mod:`depthnav.learn.metrics`). Not ``meta["threshold"]``,
which is the distance (metres) the labels call free."""
ALMOST_EMPTY = 0.01
"""An image with a smaller share of its pixels in the sensor's range is warned about as almost empty."""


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
    model_seconds: float = 0.0
    """Wall-clock seconds of the model call alone (numpy in, numpy out)."""

    def n_free(self) -> int | None:
        """How many angles a collision_free head predicts free (confidence >= FREE_PROBABILITY);
        None for the other heads, whose outputs are not free probabilities."""
        if self.head != "collision_free" or self.confidence is None:
            return None
        return int(np.sum(self.confidence >= FREE_PROBABILITY))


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


def in_range_share(depth: np.ndarray, camera: CameraConfig) -> float:
    """The share of the (H, W) image ``depth`` (metres) inside the sensor's [min_range, max_range]."""
    with np.errstate(invalid="ignore"):
        return float(np.mean((depth >= camera.min_range) & (depth <= camera.max_range)))


def predict_depth(model: LoadedModel, depth: np.ndarray, spec: str, top_k: int = 5,
                  goal: tuple[float, float] | None = None, sigma: float = 0.3, warn: bool = True) -> Prediction:
    """Rank the angles of the (H, W) depth image ``depth`` (metres, NaN = no return, the model's
    size) named ``spec`` in messages; ``warn``: say so on stderr when the image is almost empty
    or the goal lies far outside the model's angles."""
    camera = model.embodiment.camera
    valid = in_range_share(depth, camera)
    if valid < ALMOST_EMPTY and warn:
        print(f"warning: {spec} has {100 * valid:.1f}% of its pixels in the sensor's range ({camera.min_range}-"
              f"{camera.max_range} m): the model sees an almost empty image; check the units (metres) and the input",
              file=sys.stderr)
    start = time.perf_counter()
    out = model.run(depth[None])[0]
    seconds = time.perf_counter() - start
    head, angles = model.meta["head"], model.angles
    if head == "regression":
        angle = float(out)
        nearest = int(np.argmin(np.abs(angles - angle)))
        return Prediction(str(model.path), spec, head, angles, None, angle, [nearest], goal, model_seconds=seconds)
    conf = np.asarray(out, dtype=np.float64)
    k = min(top_k, len(angles))
    pred = Prediction(str(model.path), spec, head, angles, conf, None, most_confident(conf, k), goal, sigma=sigma,
                      model_seconds=seconds)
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
    """The report of ``p``: the top angles with their confidences, and the goal rules' choices."""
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
