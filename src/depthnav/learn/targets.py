"""Training targets from the stored per-angle distances (numpy only).

Best-angle rule (ties are common: most angles often reach the full length): the angles whose
distance is within ``tie_tolerance`` of the greatest are tied; the winner is the middle angle of
the longest contiguous run of tied angles (the centre of the widest free corridor), with runs of
equal length decided by the middle nearest straight ahead, then by the lower index. For a run of
even length the middle is its lower-middle index.
"""

from __future__ import annotations

import numpy as np


def collision_free_targets(distance: np.ndarray, threshold: float) -> np.ndarray:
    """(N, A) int64: 1 where the angle's free distance reaches ``threshold`` metres, else 0."""
    return (np.asarray(distance) >= threshold).astype(np.int64)


def best_angle_index(distance: np.ndarray, tie_tolerance: float) -> np.ndarray:
    """(N,) int64 index of each sample's best departure angle (module docstring's rule).

    Args:
        distance: (N, A) free distance per angle, metres.
    """
    distance = np.asarray(distance, dtype=np.float64)
    n, a = distance.shape
    tied = distance >= distance.max(axis=1, keepdims=True) - tie_tolerance
    # Run lengths: for each position, the length of the tied run ending there.
    run_end = np.zeros((n, a), dtype=np.int64)
    run_end[:, 0] = tied[:, 0]
    for j in range(1, a):
        run_end[:, j] = np.where(tied[:, j], run_end[:, j - 1] + 1, 0)
    is_end = tied & np.concatenate([~tied[:, 1:], np.ones((n, 1), bool)], axis=1)
    lengths = np.where(is_end, run_end, 0)
    middles = np.arange(a)[None, :] - (lengths - 1) + (lengths - 1) // 2  # lower-middle index
    centre = (a - 1) / 2.0
    # Score: longest first, then middle nearest the centre, then lower index.
    score = lengths * 4 * a - np.abs(middles - centre) * 2 - middles / (2.0 * a)
    score = np.where(is_end, score, -np.inf)
    best_end = score.argmax(axis=1)
    return middles[np.arange(n), best_end].astype(np.int64)


def regression_targets(distance: np.ndarray, angles: np.ndarray, tie_tolerance: float) -> np.ndarray:
    """(N,) float32 departure angle (radians) of each sample's best angle."""
    return np.asarray(angles)[best_angle_index(distance, tie_tolerance)].astype(np.float32)
