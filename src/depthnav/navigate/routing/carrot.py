"""The carrot the local planners chase: a point a fixed arc length ahead of the robot's
projection on the global path, metres, world frame."""

from __future__ import annotations

import numpy as np


class Carrot:
    """The point ``lookahead`` metres of arc length ahead of the robot's projection on a path.

    The projection only moves forwards along the path and is searched for only ``window``
    metres ahead of the last one (default: the lookahead), so a path that passes near itself
    does not make it jump."""

    def __init__(self, path: np.ndarray, lookahead: float, window: float | None = None) -> None:
        """``path`` (K, 2) way points, metres; ``lookahead`` and ``window`` metres of arc length."""
        points = np.asarray(path, dtype=float).reshape(-1, 2)
        assert len(points) >= 1, "a path needs at least one point"
        keep = np.concatenate([[True], np.any(np.diff(points, axis=0) != 0.0, axis=1)])
        points = points[keep]
        if len(points) == 1:
            points = np.concatenate([points, points])
        self.path = points
        """(K, 2) the path without repeated points, metres."""
        step = np.diff(points, axis=0)
        self.lengths = np.linalg.norm(step, axis=1)
        """(K - 1,) segment lengths, metres."""
        self.directions = step / np.maximum(self.lengths, 1e-12)[:, None]
        """(K - 1, 2) unit segment directions (zero for a one-point path)."""
        self.arc = np.concatenate([[0.0], np.cumsum(self.lengths)])
        """(K,) arc length at each way point, metres."""
        self.total = float(self.arc[-1])
        self.lookahead = float(lookahead)
        self.window = self.lookahead if window is None else float(window)
        self.progress = 0.0
        """Arc length of the robot's projection on the path, metres (never decreases)."""

    def _segment(self, s: np.ndarray | float) -> np.ndarray:
        """Index of the segment holding arc length ``s`` (the next one at a way point)."""
        k = np.searchsorted(self.arc, s, side="right") - 1
        return np.clip(k, 0, len(self.lengths) - 1)

    def point_at(self, s: np.ndarray | float) -> np.ndarray:
        """(..., 2) the path's point at arc length ``s`` (...,), clipped to the path, metres."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.total)
        k = self._segment(s)
        return self.path[k] + (s - self.arc[k])[..., None] * self.directions[k]

    def update(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project the robot at ``xy`` (x, y), metres, onto the path.

        Returns:
            (carrot (2,), the current segment's start point (2,), its unit direction (2,)): the
            carrot lies ``lookahead`` metres of arc length beyond the projection, at most at the
            path's end.
        """
        xy = np.asarray(xy, dtype=float).reshape(2)
        reach = min(self.progress + self.window, self.total)
        ks = np.arange(int(self._segment(self.progress)), int(self._segment(reach)) + 1)
        along = np.sum((xy - self.path[ks]) * self.directions[ks], axis=1)
        s = np.clip(self.arc[ks] + np.clip(along, 0.0, self.lengths[ks]), self.progress, reach)
        gaps = np.linalg.norm(self.point_at(s) - xy, axis=1)
        self.progress = float(s[int(np.argmin(gaps))])
        k = int(self._segment(self.progress))
        carrot = self.point_at(min(self.progress + self.lookahead, self.total))
        return carrot, self.path[k].copy(), self.directions[k].copy()
