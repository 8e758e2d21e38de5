"""One place that turns a head's outputs into the evaluation metrics, for models and baselines."""

from __future__ import annotations

from typing import Any

import numpy as np

from depthnav.learn.metrics import best_angle_metrics, collision_free_metrics, regression_metrics
from depthnav.learn.targets import best_angle_index, collision_free_targets


def head_metrics(head: str, outputs: np.ndarray, distance: np.ndarray, angles: np.ndarray,
                 threshold: float, tie_tolerance: float) -> dict[str, Any]:
    """Metrics of ``outputs`` against the stored distances.

    Args:
        outputs: the head's activated outputs: (N, A) p(free) for collision_free, (N, A) softmax
            for best_angle, (N,) angle in radians for regression.
        distance: (N, A) free distance per angle, metres.
    """
    best = best_angle_index(distance, tie_tolerance)
    if head == "regression":
        return regression_metrics(outputs, best, angles)
    free = collision_free_targets(distance, threshold)
    cf = collision_free_metrics(outputs, free)
    if head == "collision_free":
        return {**cf, **{f"best_{k}": v for k, v in best_angle_metrics(outputs, best, angles).items()}}
    # best angle: class metrics, plus how often its top-k confidences are collision-free
    ranked = {k: v for k, v in cf.items() if k.startswith("top")}
    return {**best_angle_metrics(outputs, best, angles), **ranked}


MAIN_METRICS: dict[str, tuple[str, ...]] = {"collision_free": ("top5_precision", "roc_auc"),
                                            "best_angle": ("top5_accuracy", "angle_mae"),
                                            "regression": ("mae", "top5_accuracy")}
"""The metrics a run's summary names for each head's held-out files (angle_mae and mae: radians)."""


def main_metrics_line(head: str, metrics: dict[str, Any]) -> str:
    """``"top5_precision 0.9913, roc_auc 0.9921"``: the head's main metrics, 4 decimals."""
    return ", ".join(f"{key} {float(metrics[key]):.4f}" for key in MAIN_METRICS[head])


def training_prior(head: str, distance: np.ndarray, angles: np.ndarray, threshold: float,
                   tie_tolerance: float) -> dict[str, Any]:
    """The trivial baseline learned from the training set, in plain lists."""
    best = best_angle_index(distance, tie_tolerance)
    return {"p_free": collision_free_targets(distance, threshold).mean(axis=0).tolist(),
            "best_frequency": (np.bincount(best, minlength=len(angles)) / len(best)).tolist(),
            "mean_angle": float(np.asarray(angles)[best].mean())}


def baseline_outputs(head: str, prior: dict[str, Any], n: int) -> np.ndarray:
    """The prior's prediction for n images, shaped like the head's outputs."""
    if head == "regression":
        return np.full(n, prior["mean_angle"])
    key = "p_free" if head == "collision_free" else "best_frequency"
    return np.tile(np.asarray(prior[key]), (n, 1))
