"""The reward's parts: the path length still to go, and one step's reward from it
(:class:`~depthnav.envs.config.RewardConfig`)."""

from __future__ import annotations

import numpy as np

from depthnav.envs.config import RewardConfig


def length_to_go(path: np.ndarray, xy: np.ndarray) -> float:
    """Metres still to go along ``path`` (K, 2) for the robot at ``xy`` (2,): the least, over the
    path's segments, of the distance to the segment's nearest point plus the path length from
    there to the end (a robot on the path has exactly the rest of the path to go)."""
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    xy = np.asarray(xy, dtype=float)[:2]
    if len(path) < 2:
        return float(np.hypot(*(xy - path[-1])))
    a, seg = path[:-1], np.diff(path, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    after = np.concatenate([np.cumsum(lengths[::-1])[::-1][1:], [0.0]])  # from each segment's end to the goal
    t = np.clip(((xy - a) * seg).sum(axis=1) / np.maximum(lengths ** 2, 1e-18), 0.0, 1.0)
    nearest = a + t[:, None] * seg
    return float(np.min(np.hypot(*(xy - nearest).T) + (1.0 - t) * lengths + after))


def step_reward(cfg: RewardConfig, progress: float, outcome: str | None) -> float:
    """``progress`` metres gained (weighted), plus the success bonus or minus the collision penalty."""
    reward = cfg.progress * progress
    if outcome == "SUCCEEDED":
        reward += cfg.success
    elif outcome == "COLLISION":
        reward -= cfg.collision
    return float(reward)
