"""What every local planner shares: the :class:`Plan` it returns, the :class:`Planner` protocol
an episode drives, and the :class:`Target` it aims at (the goal, or the global path's carrot
with the path segment it lies on). Poses are (x, y, heading), metres and radians, world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np


@dataclass
class Plan:
    """The chosen trajectory, ready to follow: world poses and (v, w) every pose_dt."""

    poses: np.ndarray
    """(P, 3) world poses (x, y, heading), the first at the robot's pose."""
    velocities: np.ndarray
    """(P, 2) linear and angular speed at each pose, m/s and rad/s."""
    candidates: np.ndarray
    """(C, P0, 3) every candidate's world poses (for pictures)."""
    checked: int
    """How many trajectories were collision-checked."""


@dataclass
class Checked:
    """One stage of candidates as a :meth:`Planner.plan` call checked them (read by recordings)."""

    poses: np.ndarray
    """(C, P, 3) world poses of every candidate of the stage."""
    first: np.ndarray
    """(C,) index of each one's first colliding pose (P when free; one past the reaching pose
    for one that reaches the goal first)."""
    reached: np.ndarray
    """(C,) bool: it reaches the goal tolerance before its first collision."""
    chosen: int = -1
    """The candidate the plan follows, -1 for none of these."""


def wrap(angle: np.ndarray | float) -> np.ndarray | float:
    """Angles wrapped to [-pi, pi), radians."""
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


def arc_lengths(poses: np.ndarray) -> np.ndarray:
    """(S, P) metres driven along poses (S, P, 3) up to each pose (0 at the first)."""
    step = np.linalg.norm(np.diff(poses[..., :2], axis=1), axis=-1)
    return np.concatenate([np.zeros((len(poses), 1)), np.cumsum(step, axis=1)], axis=1)


def free_along(run: np.ndarray, first: np.ndarray) -> np.ndarray:
    """(S,) metres driven before each candidate's first colliding pose ``first`` (S,) (P when
    free), read off its arc lengths ``run`` (S, P): 0 for one blocked at its first pose."""
    return run[np.arange(len(run)), np.maximum(np.asarray(first) - 1, 0)]


def reach_goal(poses: np.ndarray, first: np.ndarray, goal: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Goal approach: a candidate (S, P, 3) world poses that comes within ``tolerance`` metres
    of ``goal`` (2,) before its first colliding pose ``first`` (S,) is free up to there and
    ends there, whatever lies beyond (as Nav2's goal checker stops the robot in the tolerance).

    Returns:
        (first (S,), now one past the reaching pose for those that reach it; reached (S,) bool).
        A ``tolerance`` of 0 reaches nothing.
    """
    first = np.asarray(first)
    if tolerance <= 0:
        return first, np.zeros(len(first), bool)
    inside = np.hypot(poses[..., 0] - goal[0], poses[..., 1] - goal[1]) <= tolerance
    at = np.where(inside.any(axis=1), inside.argmax(axis=1), poses.shape[1])
    reached = at < first
    return np.where(reached, at + 1, first), reached


def free_length(poses: np.ndarray, first: np.ndarray) -> np.ndarray:
    """(S,) metres driven along poses (S, P, 3) before each one's first colliding pose ``first``."""
    return free_along(arc_lengths(poses), first)


@dataclass
class Target:
    """What a planner aims at: ``point`` (2,), and the line through ``path_origin`` (2,) along
    the unit ``path_dir`` (2,) (heading ``path_heading``, radians) that the path critics use."""

    point: np.ndarray
    path_origin: np.ndarray
    path_dir: np.ndarray
    path_heading: float

    @classmethod
    def towards(cls, point: np.ndarray, path_origin: np.ndarray, path_direction: np.ndarray) -> Target:
        """The target ``point`` on the path segment from ``path_origin`` along ``path_direction``
        (any length), metres."""
        d = np.asarray(path_direction, dtype=float)
        d = d / max(float(np.linalg.norm(d)), 1e-9)
        return cls(np.asarray(point, dtype=float), np.asarray(path_origin, dtype=float), d,
                   math.atan2(d[1], d[0]))


class Planner(Protocol):
    """A local planner, as an episode drives it (every family in :mod:`depthnav.navigate.local`)."""

    name: str
    knowledge: Any
    """What it checks candidates against (:mod:`depthnav.navigate.knowledge`)."""
    goal_tolerance: float
    """Candidates that enter this far of the episode's goal end there (0: off)."""
    stop_at_target: bool
    """True when the target is a carrot on a global path: a plan then ends where it comes
    closest to the carrot, so the robot replans as the carrot moves on; False (the barrel
    forest) follows the whole free part of the trajectory."""
    last_checked: int
    """Trajectories checked by the last :meth:`plan` call, found or not."""
    last_timings: dict[str, float]
    """Seconds of the last :meth:`plan` call by part: inference, generation, checking, and the
    share of generation and checking spent in fallback stages (``fallback``)."""
    last_checks: list[Checked]
    """The candidate stages the last :meth:`plan` call checked, in order."""
    last_confidence: np.ndarray | None
    """(n_angles,) the model's output on the last call's image (learned planners), else None."""

    def set_target(self, target: np.ndarray, path_origin: np.ndarray, path_direction: np.ndarray) -> None: ...

    def plan(self, depth: np.ndarray, pose: tuple[float, float, float], v: float, w: float) -> Plan | None: ...


class TargetFollower:
    """The part every family shares: its knowledge, its target (the episode's goal until the
    route sets another) and the counters an episode reads after each plan."""

    name = ""
    stop_at_target = False
    goal_tolerance = 0.0
    """Goal approach (:func:`reach_goal`) within this many metres of the episode's goal; 0 (the
    default, and ``planner.goal_approach: false``) turns it off. The episode sets it."""

    def __init__(self, knowledge: Any, goal: tuple[float, float]) -> None:
        self.knowledge = knowledge
        self.last_checked = 0
        self.last_timings: dict[str, float] = {}
        self.last_checks: list[Checked] = []
        self.last_confidence: np.ndarray | None = None
        goal_xy = np.asarray(goal, dtype=float)
        self.final_goal = goal_xy
        """(2,) the episode's goal, metres (the target may be a carrot short of it)."""
        self.set_target(goal_xy, np.zeros(2), goal_xy)

    def set_target(self, target: np.ndarray, path_origin: np.ndarray, path_direction: np.ndarray) -> None:
        """Aim at ``target`` (x, y), metres, world frame: the final goal or the global path's
        carrot; the path critics measure against the line through ``path_origin`` along
        ``path_direction`` (the global path's current segment)."""
        self.target = Target.towards(target, path_origin, path_direction)

    @property
    def goal(self) -> np.ndarray:
        """(2,) the point aimed at now, metres."""
        return self.target.point

    def _reset_timings(self) -> dict[str, float]:
        """Start a plan call's records: its clocks (returned), its checks and the model's output."""
        self.last_checks, self.last_confidence = [], None
        self.last_timings = {"inference": 0.0, "generation": 0.0, "checking": 0.0, "fallback": 0.0}
        return self.last_timings
