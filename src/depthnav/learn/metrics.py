"""Metrics that tell a planner whether the model's samples are good (numpy only)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

TOP_K = (1, 3, 5, 7)


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve by the rank-sum statistic (ties get average ranks); NaN when one
    class is absent."""
    scores = np.asarray(scores, dtype=np.float64).ravel()
    labels = np.asarray(labels).ravel().astype(bool)
    n_pos, n_neg = int(labels.sum()), int((~labels).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(scores, kind="mergesort")
    sorted_scores = scores[order]
    ranks = np.empty(len(scores))
    # Average ranks over runs of equal scores.
    boundaries = np.flatnonzero(np.diff(sorted_scores)) + 1
    starts = np.concatenate([[0], boundaries])
    ends = np.concatenate([boundaries, [len(scores)]])
    avg = (starts + ends - 1) / 2.0 + 1.0
    ranks[order] = np.repeat(avg, ends - starts)
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def _prf(tp: np.ndarray, fp: np.ndarray, fn: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.where(tp + fp > 0, tp / (tp + fp), 0.0)
        recall = np.where(tp + fn > 0, tp / (tp + fn), 0.0)
        f1 = np.where(precision + recall > 0, 2 * precision * recall / (precision + recall), 0.0)
    return precision, recall, f1


def top_k_indices(scores: np.ndarray, k: int) -> np.ndarray:
    """(N, k) indices of the k highest scores per row, ties to the lower index."""
    return np.argsort(-np.asarray(scores), axis=1, kind="stable")[:, :k]


def collision_free_metrics(p_free: np.ndarray, truth: np.ndarray) -> dict[str, Any]:
    """Per-angle binary metrics at p >= 0.5, ROC AUC, and top-k precision.

    Args:
        p_free: (N, A) confidence that each angle is collision-free.
        truth: (N, A) 0/1 true collision-free labels.
    """
    truth = np.asarray(truth).astype(bool)
    pred = np.asarray(p_free) >= 0.5
    tp_a, fp_a = (pred & truth).sum(0), (pred & ~truth).sum(0)
    fn_a = (~pred & truth).sum(0)
    precision_a, recall_a, f1_a = _prf(tp_a, fp_a, fn_a)
    precision, recall, f1 = _prf(tp_a.sum(), fp_a.sum(), fn_a.sum())
    out: dict[str, Any] = {
        "accuracy": float((pred == truth).mean()),
        "precision": float(precision), "recall": float(recall), "f1": float(f1),
        "roc_auc": roc_auc(p_free, truth),
        "per_angle": {"accuracy": (pred == truth).mean(0).tolist(), "precision": precision_a.tolist(),
                      "recall": recall_a.tolist(), "f1": f1_a.tolist()},
    }
    rows = np.arange(truth.shape[0])[:, None]
    out["accuracy_ci95"] = image_mean_interval((pred == truth).mean(1))
    n_free = truth.sum(axis=1)
    out["images_with_free"] = float((n_free > 0).mean())
    for k in TOP_K:
        chosen = truth[rows, top_k_indices(p_free, k)]
        out[f"top{k}_precision"] = float(chosen.mean())
        out[f"top{k}_any_free"] = float(chosen.any(axis=1).mean())
        out[f"top{k}_precision_ci95"] = image_mean_interval(chosen.mean(1))
        out[f"top{k}_of_achievable"] = of_achievable(chosen, n_free, k)
    return out


def of_achievable(chosen: np.ndarray, n_free: np.ndarray, k: int) -> float:
    """The top-k hits as a share of the most any ranking could get, min(k, free angles), averaged
    over the images with at least one free angle (NaN when none has): top-k precision that an
    image with fewer than k free angles (an on-policy image facing a wall) cannot hold down.

    Args:
        chosen: (N, k) whether each of the top k angles is free.
        n_free: (N,) free angles of each image.
    """
    some = n_free > 0
    if not some.any():
        return float("nan")
    return float((chosen[some].sum(axis=1) / np.minimum(n_free[some], k)).mean())


def image_mean_interval(per_image: np.ndarray) -> list[float]:
    """[low, high] 95% interval of the mean of ``per_image`` (N,) values, one per image: the
    normal approximation over images (the angles of one image are not independent, so the
    image is the unit), mean +- 1.96 sd / sqrt(N); [mean, mean] for a single image."""
    values = np.asarray(per_image, dtype=np.float64)
    mean = float(values.mean())
    if len(values) < 2:
        return [mean, mean]
    half = 1.96 * float(values.std(ddof=1)) / math.sqrt(len(values))
    return [mean - half, mean + half]


def best_angle_metrics(class_scores: np.ndarray, true_index: np.ndarray, angles: np.ndarray) -> dict[str, float]:
    """Top-1 and top-5 accuracy and mean absolute angle error (radians) of the winning class."""
    top5 = top_k_indices(class_scores, 5)
    true_index = np.asarray(true_index)
    return {"top1_accuracy": float((top5[:, 0] == true_index).mean()),
            "top5_accuracy": float((top5 == true_index[:, None]).any(axis=1).mean()),
            "angle_mae": float(np.abs(angles[top5[:, 0]] - angles[true_index]).mean())}


def regression_metrics(pred_angle: np.ndarray, true_index: np.ndarray, angles: np.ndarray) -> dict[str, float]:
    """The best-angle metrics for a regressed angle (classes ranked by distance to it) and its
    mean absolute error against the target angle, radians."""
    pred_angle = np.asarray(pred_angle, dtype=np.float64)
    closeness = -np.abs(pred_angle[:, None] - angles[None, :])
    out = best_angle_metrics(closeness, true_index, angles)
    out["mae"] = float(np.abs(pred_angle - angles[np.asarray(true_index)]).mean())
    return out
