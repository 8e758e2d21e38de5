"""The paper's goal rules, turning per-angle confidences into candidate angles (numpy only).

The goal (x, y) is in the robot's frame, metres; its direction g = atan2(y, x), radians.
- to-goal: the k most confident angles plus the grid angle nearest g;
- Gaussian goal bias: confidence x exp(-(a - g)^2 / (2 sigma^2)), then the top k.
"""

from __future__ import annotations

import math

import numpy as np

from depthnav.errors import DepthnavError


def goal_direction(goal: tuple[float, float]) -> float:
    """Direction of the goal from the robot, radians."""
    return math.atan2(goal[1], goal[0])


def most_confident(scores: np.ndarray, k: int) -> list[int]:
    """Indices of the k largest scores, ties to the lower index."""
    return [int(i) for i in np.argsort(-np.asarray(scores), kind="stable")[:k]]


def to_goal_angles(confidence: np.ndarray, angles: np.ndarray, goal: tuple[float, float], k: int) -> list[int]:
    """The top k angle indices plus the index nearest the goal direction (if not already in)."""
    top = most_confident(confidence, k)
    nearest = int(np.argmin(np.abs(angles - goal_direction(goal))))
    return top + ([nearest] if nearest not in top else [])


def gaussian_goal_bias(confidence: np.ndarray, angles: np.ndarray, goal: tuple[float, float],
                       sigma: float) -> np.ndarray:
    """Confidences weighted by a Gaussian (std ``sigma`` radians) centred on the goal direction."""
    return confidence * np.exp(-((angles - goal_direction(goal)) ** 2) / (2.0 * sigma * sigma))


def parse_goal(text: str) -> tuple[float, float]:
    """``"X,Y"`` (metres) as a finite point, or a one-line error."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise DepthnavError(f"--goal {text!r} must be X,Y in metres in the robot frame, e.g. --goal 8,1.5") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise DepthnavError(f"--goal {text!r} must be finite X,Y in metres")
    return x, y
