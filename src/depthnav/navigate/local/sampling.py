"""The sampling planners' common core: candidates from the robot's state, every one checked
against the planner's knowledge in one pass, the survivors scored by the shared critics at their
closest approach to the target, the best one returned up to its first collision.

A family (:mod:`.exhaustive`, :mod:`.dwa`, :mod:`.learned`) says which candidates to try, in
stages: a later stage (a learned planner's fallback) is tried only while nothing survives.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from depthnav.config import GenerateConfig
from depthnav.config.planner import PlannerConfig
from depthnav.navigate.geometry import to_world
from depthnav.navigate.local.base import Checked, Plan, TargetFollower, arc_lengths, free_along, reach_goal
from depthnav.navigate.local.critics import CriticSet, Scored
from depthnav.trajectory import initial_state, integrate

SCORE_CRITICS = ("goal_heading", "path_heading", "path_distance", "goal_distance", "obstacle")
"""The paper's five terms, in the order they are added."""


def knowledge_state(knowledge: Any) -> object:
    """What identifies the knowledge's state: its ``version`` when it keeps one, else the bytes'
    hash of what it checks against (the cost map's inflated cells, or the depth image)."""
    version = getattr(knowledge, "version", None)
    if version is not None:
        return version
    held = getattr(knowledge, "inflated", None)
    held = getattr(knowledge, "depth", None) if held is None else held
    seen_from = getattr(knowledge, "pose", None)  # where PiPS's image was taken
    return None if held is None else (held.shape, hash(np.ascontiguousarray(held).tobytes()), seen_from)


class SamplingPlanner(TargetFollower):
    """Departure-angle (or arc) candidates, checked and scored. ``embodiment`` is the
    generation config the models carry: the robot's limits and the trajectory family
    (integrated at ``planner.integration_dt``) come from it."""

    checks = True
    """False: the winner is executed unchecked (the naive planner)."""

    def __init__(self, cfg: PlannerConfig, embodiment: GenerateConfig, knowledge: Any,
                 goal: tuple[float, float]) -> None:
        super().__init__(knowledge, goal)
        self.cfg = cfg
        self.robot, traj = embodiment.robot, embodiment.trajectory
        self.pose_dt, self.max_angle = traj.pose_dt, traj.max_angle
        self.traj_cfg = type(traj)(**{**vars(traj), "integration_dt": cfg.integration_dt})
        self.critics = CriticSet(SCORE_CRITICS, cfg.score)
        self._cache: dict[tuple, np.ndarray] = {}
        self._cache_state: object = None

    # -- what a family says -----------------------------------------------------------------
    def stages(self, depth: np.ndarray, pose: tuple[float, float, float],
               timings: dict[str, float]) -> list[np.ndarray | None]:
        """The candidate stages to try in order: departure angles (radians), or None for the
        family's own candidates (:meth:`candidates`)."""
        raise NotImplementedError

    def candidates(self, angles: np.ndarray | None, pose: tuple[float, float, float], v: float,
                   w: float) -> tuple[np.ndarray, np.ndarray]:
        """((C, P, 3) world poses, (C, P, 2) (v, w)) of the departure ``angles`` from the
        current speed and turn rate, by the dataset's trajectory generator."""
        assert angles is not None
        state0 = initial_state(self.traj_cfg, len(angles))
        state0[:, 3], state0[:, 4] = v, w
        states = integrate(self.traj_cfg, self.robot, angles, state0)
        return to_world(states[..., :3], pose), states[..., 3:5]

    # -- planning ---------------------------------------------------------------------------
    def plan(self, depth: np.ndarray, pose: tuple[float, float, float], v: float, w: float) -> Plan | None:
        """The best surviving candidate from this state, or None when none survives; every
        stage's checks are counted."""
        timings = self._reset_timings()
        self.last_checked = 0
        for i, stage in enumerate(self.stages(depth, pose, timings)):
            before = timings["generation"] + timings["checking"]
            found = self._best(stage, pose, v, w, timings)
            if i > 0:  # a fallback stage: its generation and checking are the fallback's share
                timings["fallback"] += timings["generation"] + timings["checking"] - before
            self.last_checked += found.checked if isinstance(found, Plan) else found
            if isinstance(found, Plan):
                found.checked = self.last_checked
                return found
        return None

    def _checked(self, poses: np.ndarray, key: tuple) -> tuple[np.ndarray, int]:
        """(the first colliding pose of each candidate (C,), the checks that ran) for candidates
        (C, P, 3) from the state ``key``: a replanning from the same state against the same
        knowledge (the robot standing still, its image or map unchanged) reuses the last answer
        and runs no check."""
        state = knowledge_state(self.knowledge)
        if state != self._cache_state:
            self._cache, self._cache_state = {}, state
        first = self._cache.get(key)
        if first is not None:
            return first, 0
        first = self.knowledge.first_collision(poses)
        self._cache[key] = first
        return first, len(poses)

    def _best(self, angles: np.ndarray | None, pose: tuple[float, float, float], v: float, w: float,
              timings: dict[str, float]) -> Plan | int:
        """The best surviving candidate of one stage, or the number of trajectories checked
        when none survives."""
        t0 = time.perf_counter()
        poses, vel = self.candidates(angles, pose, v, w)
        timings["generation"] += time.perf_counter() - t0
        n, p = poses.shape[:2]
        if self.checks:
            t0 = time.perf_counter()
            first, checked = self._checked(poses, (tuple(pose), v, w, None if angles is None else angles.tobytes()))
            timings["checking"] += time.perf_counter() - t0
        else:
            first, checked = np.full(n, p), 0
        first, reached = reach_goal(poses, first, self.final_goal, self.goal_tolerance)
        self.last_checks.append(Checked(poses, first, reached))
        run = arc_lengths(poses)
        last = np.maximum(first - 1, 0)
        free = free_along(run, first)
        alive = (free >= self.cfg.score.min_free_distance) | reached if self.checks else np.ones(n, bool)
        if not alive.any():
            return checked
        # Score each candidate where its free part comes closest to the target (a trajectory that
        # passes the target is not penalised for what it would do after).
        gap = np.linalg.norm(poses[..., :2] - self.goal, axis=-1)
        gap[np.arange(p)[None, :] > last[:, None]] = np.inf
        closest = gap.argmin(axis=1)
        blocked = np.where(reached, 0.0, 1.0 - free / np.maximum(run[:, -1], 1e-9))
        cost = self.critics.total(Scored(poses[np.arange(n), closest][:, None], blocked, self.target))
        cost[~alive] = np.inf
        best = int(np.argmin(cost))
        self.last_checks[-1].chosen = best
        end = int(last[best])
        if self.stop_at_target and not reached[best]:  # follow the carrot: stop nearest it, plan again
            least = int(np.searchsorted(run[best], self.cfg.score.min_free_distance))
            end = min(end, max(int(closest[best]), least))
        return Plan(poses[best, : end + 1], vel[best, : end + 1], poses, checked)
