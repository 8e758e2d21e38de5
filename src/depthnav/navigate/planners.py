"""The local planners: candidate trajectories from the robot's current state, collision checks
against what the robot knows, the paper's five-term score, and the winner.

Candidates are built in the robot's current frame by the dataset's trajectory generator (the
near-identity controller from the current speed and turn rate) or, for DWA, as constant (v, w)
arcs inside the dynamic window, then moved to the world frame.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.goal import gaussian_goal_bias, most_confident, to_goal_angles
from depthnav.navigate.knowledge import to_world
from depthnav.trajectory import angle_grid, initial_state, integrate

PLANNERS = ("exhaustive", "dwa", "mppi", "learned_to_goal", "learned_gaussian", "naive")
NEEDS_HEAD = {"learned_to_goal": "collision_free", "learned_gaussian": "collision_free", "naive": "best_angle"}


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


def wrap(angle: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


class LocalPlanner:
    """One planner (``name`` in PLANNERS) using ``knowledge`` and, for learned ones, ``model``.

    ``world`` is the generation config the models carry: the robot's limits and the trajectory
    family (integrated at planner.integration_dt) come from it."""

    def __init__(self, name: str, cfg: NavigateConfig, world: GenerateConfig, knowledge: Any,
                 model: Any = None) -> None:
        self.name, self.cfg, self.knowledge, self.model = name, cfg, knowledge, model
        self.robot, traj = world.robot, world.trajectory
        self.pose_dt, self.max_angle = traj.pose_dt, traj.max_angle
        self.traj_cfg = type(traj)(**{**vars(traj), "integration_dt": cfg.planner.integration_dt})
        self.set_target(np.asarray(cfg.forest.goal, dtype=float), np.zeros(2), np.asarray(cfg.forest.goal, dtype=float))

    stop_at_target = False
    """True when the target is a carrot on a global path: a plan then ends where it comes
    closest to the carrot (or after min_free_distance), so the robot replans as the carrot
    moves on; False (the barrel forest) follows the whole free part of the trajectory."""

    def set_target(self, target: np.ndarray, path_origin: np.ndarray, path_direction: np.ndarray) -> None:
        """Aim at ``target`` (x, y), metres, world frame: the final goal or the global path's
        carrot; the path terms of the score measure against the line through ``path_origin``
        along ``path_direction`` (the global path's current segment)."""
        self.goal = np.asarray(target, dtype=float)
        self.path_origin = np.asarray(path_origin, dtype=float)
        d = np.asarray(path_direction, dtype=float)
        self.path_dir = d / max(float(np.linalg.norm(d)), 1e-9)
        self.path_heading = math.atan2(self.path_dir[1], self.path_dir[0])

    # -- candidates -------------------------------------------------------------------------
    def _angle_family(self, angles: np.ndarray, pose: tuple[float, float, float], v: float,
                      w: float) -> tuple[np.ndarray, np.ndarray]:
        state0 = initial_state(self.traj_cfg, len(angles))
        state0[:, 3], state0[:, 4] = v, w
        states = integrate(self.traj_cfg, self.robot, angles, state0)
        return to_world(states[..., :3], pose), states[..., 3:5]

    def _dwa_arcs(self, pose: tuple[float, float, float], v: float, w: float) -> tuple[np.ndarray, np.ndarray]:
        r, p = self.robot, self.cfg.planner
        vs = np.linspace(max(0.05, v - r.max_accel * p.dwa_window), min(r.max_speed, v + r.max_accel * p.dwa_window),
                         p.dwa_speeds)
        ws = np.linspace(max(-r.max_turn_rate, w - r.max_turn_accel * p.dwa_window),
                         min(r.max_turn_rate, w + r.max_turn_accel * p.dwa_window), p.dwa_turn_rates)
        vv, ww = (a.ravel() for a in np.meshgrid(vs, ws, indexing="ij"))
        t = np.arange(int(round(p.dwa_horizon / self.pose_dt)) + 1) * self.pose_dt
        th = ww[:, None] * t[None, :]
        safe_w = np.where(np.abs(ww) < 1e-9, 1.0, ww)[:, None]
        x = np.where(np.abs(ww[:, None]) < 1e-9, vv[:, None] * t, vv[:, None] * np.sin(th) / safe_w)
        y = np.where(np.abs(ww[:, None]) < 1e-9, 0.0, vv[:, None] * (1 - np.cos(th)) / safe_w)
        local = np.stack([x, y, th], axis=-1)
        vel = np.stack([np.broadcast_to(vv[:, None], x.shape), np.broadcast_to(ww[:, None], x.shape)], axis=-1)
        return to_world(local, pose), vel

    def _model_angles(self, depth: np.ndarray, pose: tuple[float, float, float]) -> tuple[np.ndarray, float]:
        t0 = time.perf_counter()
        out = self.model.run(depth[None])[0]
        spent = time.perf_counter() - t0
        angles = self.model.angles
        gx, gy = self.goal[0] - pose[0], self.goal[1] - pose[1]
        local_goal = (math.cos(pose[2]) * gx + math.sin(pose[2]) * gy, -math.sin(pose[2]) * gx + math.cos(pose[2]) * gy)
        k = self.cfg.planner.k
        if self.name == "naive":
            chosen = [int(np.argmax(out))]
        elif self.name == "learned_to_goal":
            chosen = to_goal_angles(np.asarray(out), angles, local_goal, k)
            self._ranking = np.asarray(most_confident(np.asarray(out), len(angles)))
        else:
            biased = gaussian_goal_bias(np.asarray(out), angles, local_goal, self.cfg.planner.sigma)
            chosen = most_confident(biased, k)
            self._ranking = np.asarray(most_confident(biased, len(angles)))
        return angles[np.asarray(chosen, dtype=int)], spent

    # -- planning ---------------------------------------------------------------------------
    last_checked = 0
    """Trajectories checked by the last :meth:`plan` call, found or not (fallback stages included)."""
    last_timings: dict[str, float] = {}
    """Seconds of the last :meth:`plan` call by part: inference, generation, checking."""

    def plan(self, depth: np.ndarray, pose: tuple[float, float, float], v: float, w: float) -> Plan | None:
        """The best surviving candidate from this state, or None when none survives.

        A learned planner whose candidates are all rejected falls back as ``planner.fallback``
        says (the paper's failure analysis): ``widen`` checks the next k most confident angles,
        then the next, until every model angle was tried, then the exhaustive family;
        ``exhaustive`` goes to the exhaustive family at once. Every extra check is counted."""
        self.last_timings = timings = {"inference": 0.0, "generation": 0.0, "checking": 0.0}
        if self.name in NEEDS_HEAD:
            angles, timings["inference"] = self._model_angles(depth, pose)
        elif self.name == "exhaustive":
            angles = angle_grid(self.max_angle, self.cfg.planner.exhaustive_angles)
        stages = [angles if self.name != "dwa" else None]
        fallback = self.cfg.planner.fallback
        if self.name in ("learned_to_goal", "learned_gaussian") and fallback != "none":
            if fallback == "widen":
                tried = {round(float(a), 12) for a in angles}
                rest = [a for a in self.model.angles[self._ranking] if round(float(a), 12) not in tried]
                k = self.cfg.planner.k
                stages += [np.asarray(rest[i:i + k]) for i in range(0, len(rest), k)]
            stages.append(angle_grid(self.max_angle, self.cfg.planner.exhaustive_angles))
        self.last_checked = 0
        for stage in stages:  # the fallback's stages are tried only while nothing survives
            found = self._best(stage, pose, v, w, timings)
            self.last_checked += found.checked if isinstance(found, Plan) else found
            if isinstance(found, Plan):
                found.checked = self.last_checked
                return found
        return None

    def _best(self, angles: np.ndarray | None, pose: tuple[float, float, float], v: float, w: float,
              timings: dict[str, float]) -> Plan | int:
        """The best surviving candidate of the departure ``angles`` (None: the DWA arcs), or the
        number of trajectories checked when none survives."""
        t0 = time.perf_counter()
        if angles is None:
            poses, vel = self._dwa_arcs(pose, v, w)
        else:
            poses, vel = self._angle_family(angles, pose, v, w)
        timings["generation"] += time.perf_counter() - t0
        n, p = poses.shape[:2]
        if self.name == "naive":
            first = np.full(n, p)  # executed without a check
            checked = 0
        else:
            t0 = time.perf_counter()
            first = self.knowledge.first_collision(poses)
            timings["checking"] += time.perf_counter() - t0
            checked = n
        step = np.linalg.norm(np.diff(poses[..., :2], axis=1), axis=-1)
        run = np.concatenate([np.zeros((n, 1)), np.cumsum(step, axis=1)], axis=1)
        last = np.maximum(first - 1, 0)
        free = run[np.arange(n), last]
        alive = free >= self.cfg.planner.min_free_distance if self.name != "naive" else np.ones(n, bool)
        if not alive.any():
            return checked
        # Score each candidate where its free part comes closest to the goal (a trajectory that
        # passes the goal is not penalised for what it would do after).
        gap = np.linalg.norm(poses[..., :2] - self.goal, axis=-1)
        gap[np.arange(p)[None, :] > last[:, None]] = np.inf
        closest = gap.argmin(axis=1)
        cost = self._score(poses[np.arange(n), closest], free / np.maximum(run[:, -1], 1e-9))
        cost[~alive] = np.inf
        best = int(np.argmin(cost))
        end = int(last[best])
        if self.stop_at_target:  # follow the carrot: stop where it comes closest, then plan again
            least = int(np.searchsorted(run[best], self.cfg.planner.min_free_distance))
            end = min(end, max(int(closest[best]), least))
        return Plan(poses[best, : end + 1], vel[best, : end + 1], poses, checked)

    def _score(self, ends: np.ndarray, free_share: np.ndarray) -> np.ndarray:
        """The paper's five terms (lower is better) at each candidate's evaluation pose (C, 3)."""
        p = self.cfg.planner
        to_goal = self.goal[None, :] - ends[:, :2]
        goal_heading = np.abs(wrap(ends[:, 2] - np.arctan2(to_goal[:, 1], to_goal[:, 0])))
        path_heading = np.abs(wrap(ends[:, 2] - self.path_heading))
        rel = ends[:, :2] - self.path_origin
        path_distance = np.abs(rel[:, 0] * self.path_dir[1] - rel[:, 1] * self.path_dir[0])
        goal_distance = np.linalg.norm(to_goal, axis=1)
        return (p.goal_heading * goal_heading + p.path_heading * path_heading + p.path_distance * path_distance
                + p.goal_distance * goal_distance + p.obstacle * (1.0 - free_share))


def make_planner(name: str, cfg: NavigateConfig, world: GenerateConfig, knowledge: Any, model: Any = None,
                 seed: int = 0) -> Any:
    """The planner called ``name``: MPPI (seeded by ``seed``), or a :class:`LocalPlanner`."""
    if name == "mppi":
        from depthnav.navigate.mppi import MPPIPlanner

        return MPPIPlanner(cfg, world, knowledge, seed)
    return LocalPlanner(name, cfg, world, knowledge, model)
