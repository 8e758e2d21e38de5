"""Named critics: the cost terms the sampling planners and MPPI score candidates with.

As in Nav2's MPPI controller, each critic is one class with one job and its own weight (from
``planner.score``), and a planner is a list of critic names; :class:`CriticSet` adds them up in
that order and hands out each critic's weighted cost on request. A candidate is scored on a
stretch of its poses (:class:`Scored`): the sampling planners score the single pose where the
free part comes closest to the target, MPPI the whole rollout; pose critics read the stretch's
last pose, the path-distance critic averages over the stretch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

from depthnav.config.planner import ScoreConfig
from depthnav.navigate.local.base import Target, wrap


@dataclass
class Scored:
    """The candidates as the critics see them."""

    poses: np.ndarray
    """(S, Q, 3) the stretch each candidate is scored on (world frame); its last pose is the
    evaluation pose."""
    blocked: np.ndarray
    """(S,) the share of each candidate that is blocked, 0 (free to its end) to 1."""
    target: Target


class Critic(Protocol):
    name: str

    def cost(self, scored: Scored) -> np.ndarray:
        """(S,) the unweighted cost of each candidate (lower is better)."""
        ...


class GoalDistance:
    """Metres from the evaluation pose to the target."""

    name = "goal_distance"

    def cost(self, scored: Scored) -> np.ndarray:
        return np.linalg.norm(scored.target.point[None, :] - scored.poses[:, -1, :2], axis=1)


class GoalHeading:
    """|evaluation heading - direction from the evaluation pose to the target|, radians."""

    name = "goal_heading"

    def cost(self, scored: Scored) -> np.ndarray:
        end = scored.poses[:, -1]
        to_goal = scored.target.point[None, :] - end[:, :2]
        return np.abs(wrap(end[:, 2] - np.arctan2(to_goal[:, 1], to_goal[:, 0])))


class PathHeading:
    """|evaluation heading - the path segment's heading|, radians."""

    name = "path_heading"

    def cost(self, scored: Scored) -> np.ndarray:
        return np.abs(wrap(scored.poses[:, -1, 2] - scored.target.path_heading))


class PathDistance:
    """Mean distance of the scored poses from the path segment's line, metres."""

    name = "path_distance"

    def cost(self, scored: Scored) -> np.ndarray:
        t = scored.target
        rel = scored.poses[..., :2] - t.path_origin
        return np.abs(rel[..., 0] * t.path_dir[1] - rel[..., 1] * t.path_dir[0]).mean(axis=1)


class Obstacle:
    """The candidate's blocked share."""

    name = "obstacle"

    def cost(self, scored: Scored) -> np.ndarray:
        return np.asarray(scored.blocked, dtype=float)


CRITICS: dict[str, type] = {c.name: c for c in (GoalDistance, GoalHeading, PathHeading, PathDistance, Obstacle)}
"""Every critic by name."""


class CriticSet:
    """The critics ``names`` (in summing order), each weighted by its ``planner.score`` key."""

    def __init__(self, names: Sequence[str], score: ScoreConfig) -> None:
        self.critics = [(CRITICS[n](), float(getattr(score, n))) for n in names]

    def costs(self, scored: Scored) -> dict[str, np.ndarray]:
        """Each critic's weighted cost (S,), by name."""
        return {critic.name: weight * critic.cost(scored) for critic, weight in self.critics}

    def total(self, scored: Scored) -> np.ndarray:
        """(S,) the weighted sum of the critics, added in the set's order."""
        total = None
        for cost in self.costs(scored).values():
            total = cost if total is None else total + cost
        assert total is not None, "a critic set needs at least one critic"
        return total
