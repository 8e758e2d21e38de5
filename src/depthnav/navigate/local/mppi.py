"""MPPI (model predictive path integral control, Williams et al. 2017), the strong sampling
baseline; Nav2's MPPI controller is its best-known open implementation.

Every replanning samples ``mppi_samples`` control sequences (v, w) as Gaussian perturbations of
the last solution, rolls them out through the unicycle model within the robot's limits, scores
them with critic costs and the collision check of the planner's knowledge, and averages them
with softmax weights exp(-cost / temperature). The average, rolled out and checked once more, is
the plan. Its critics are the shared ones of :mod:`.critics` (goal distance, goal heading, path
distance, obstacle; ``planner.score``), its own settings ``planner.mppi``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from depthnav.config import GenerateConfig, RobotConfig
from depthnav.config.planner import PlannerConfig
from depthnav.navigate.local.base import Checked, Plan, TargetFollower, free_length, reach_goal
from depthnav.navigate.local.critics import CriticSet, Scored

COLLISION_COST = 1000.0
"""Cost of a sample per unit of its blocked share (the share of its poses from the first
colliding one on), in units of the batch's critic range (the critics are normalised to [0, 1]):
a sample that loses even its last pose weighs at most exp(-34 / temperature) of the best free one."""

PICTURE_CANDIDATES = 50
"""At most this many of the sampled rollouts travel in ``Plan.candidates`` (for pictures)."""

MPPI_CRITICS = ("goal_distance", "goal_heading", "path_distance", "obstacle")
"""The critics MPPI adds up, in that order."""


def clip_controls(controls: np.ndarray, v0: float, w0: float, robot: RobotConfig, dt: float) -> np.ndarray:
    """Controls (S, T, 2) (v m/s, w rad/s per step of ``dt`` s) made feasible from the current
    (v0, w0): each step changes v by at most max_accel dt and w by at most max_turn_accel dt,
    within 0 <= v <= max_speed (no reversing: the camera looks forward) and |w| <= max_turn_rate."""
    out = np.empty_like(controls, dtype=float)
    dv, dw = robot.max_accel * dt, robot.max_turn_accel * dt
    v = np.full(controls.shape[0], float(v0))
    w = np.full(controls.shape[0], float(w0))
    for t in range(controls.shape[1]):
        v = np.clip(np.clip(controls[:, t, 0], v - dv, v + dv), 0.0, robot.max_speed)
        w = np.clip(np.clip(controls[:, t, 1], w - dw, w + dw), -robot.max_turn_rate, robot.max_turn_rate)
        out[:, t, 0], out[:, t, 1] = v, w
    return out


def rollout(pose: tuple[float, float, float], controls: np.ndarray, dt: float) -> np.ndarray:
    """World poses (S, T + 1, 3) (x, y metres, heading radians) of the unicycle x' = v cos th,
    y' = v sin th, th' = w from ``pose``, the controls (S, T, 2) held for ``dt`` s each (exact
    arcs)."""
    s, steps = controls.shape[:2]
    out = np.empty((s, steps + 1, 3))
    out[:, 0] = pose
    x, y, th = (np.full(s, float(c)) for c in pose)
    for t in range(steps):
        half = 0.5 * controls[:, t, 1] * dt
        chord = controls[:, t, 0] * dt * np.sinc(half / np.pi)  # 2 v/w sin(w dt / 2), v dt at w = 0
        x = x + chord * np.cos(th + half)
        y = y + chord * np.sin(th + half)
        th = th + 2.0 * half
        out[:, t + 1, 0], out[:, t + 1, 1], out[:, t + 1, 2] = x, y, th
    return out


class MPPIPlanner(TargetFollower):
    """MPPI on ``knowledge`` (perception or cost map) with ``planner.mppi``'s settings and the
    shared critics' weights.

    ``embodiment`` is the generation config the models carry: the robot's limits and the pose
    step come from it. ``seed`` seeds the sampling, so episodes are deterministic."""

    name = "mppi"

    def __init__(self, cfg: PlannerConfig, embodiment: GenerateConfig, knowledge: Any, goal: tuple[float, float],
                 seed: int = 0) -> None:
        super().__init__(knowledge, goal)
        self.cfg, self.mppi = cfg, cfg.mppi
        self.critic_set = CriticSet(MPPI_CRITICS, cfg.score)
        self.robot, self.dt = embodiment.robot, embodiment.trajectory.pose_dt
        self.steps = max(1, round(self.mppi.horizon / self.dt))
        """Control steps of pose_dt seconds in the horizon."""
        self.rng = np.random.default_rng(seed)
        self.solution: np.ndarray | None = None
        """(T, 2) the last plan's control sequence, None before the first plan or after a failed one."""
        self.solution_poses: np.ndarray | None = None
        """(T + 1, 3) the last solution's rollout, world frame."""

    # -- sampling ---------------------------------------------------------------------------
    def warm_start(self, pose: tuple[float, float, float], v: float, w: float) -> np.ndarray:
        """(T, 2) the sequence to perturb: the last solution shifted by the steps the robot has
        driven of it since (read off its rollout's pose nearest the current one; one step in
        Nav2, which replans every control period), its last control repeated at the end; the
        current (v, w) held throughout when there is none."""
        if self.solution is None or self.solution_poses is None:
            return np.tile([float(v), float(w)], (self.steps, 1))
        gaps = np.hypot(self.solution_poses[:, 0] - pose[0], self.solution_poses[:, 1] - pose[1])
        shift = int(np.argmin(gaps))
        rest = self.solution[shift:]
        pad = np.repeat(self.solution[-1:], self.steps - len(rest), axis=0)
        return np.concatenate([rest, pad])

    def noise(self) -> np.ndarray:
        """(S, T, 2) perturbations, m/s and rad/s; the first sample's are zero (the unperturbed
        last solution is one of the samples)."""
        m = self.mppi
        noise = self.rng.standard_normal((m.samples, self.steps, 2)) * np.array([m.noise_v, m.noise_w])
        noise[0] = 0.0
        return noise

    def critics(self, poses: np.ndarray, blocked: np.ndarray) -> np.ndarray:
        """(S,) weighted critic costs of rollouts (S, T + 1, 3) with blocked shares (S,): goal
        distance and goal heading at the end pose, path distance averaged over the poses, the
        blocked share (:mod:`.critics`)."""
        return self.critic_set.total(Scored(poses, blocked, self.target))

    def _survives(self, poses: np.ndarray, first: np.ndarray) -> np.ndarray:
        """(S,) bool: the rollout (S, T + 1, 3) is collision-free over the whole horizon, or its
        free part before the first colliding pose ``first`` (S,) is at least min_free_distance
        long (a slow sequence that never collides is safe however short)."""
        return (first >= poses.shape[1]) | (free_length(poses, first) >= self.cfg.score.min_free_distance)

    # -- planning ---------------------------------------------------------------------------
    def plan(self, depth: np.ndarray, pose: tuple[float, float, float], v: float, w: float) -> Plan | None:
        """The plan from ``pose`` (x, y metres, heading radians) at speed ``v`` m/s and turn rate
        ``w`` rad/s: the weighted mean of this replanning's samples, truncated at its first
        collision; the lowest-cost sample when the mean does not survive (see _survives); None
        when no sample survives. ``depth`` is unused: the caller gave it to the knowledge."""
        timings = self._reset_timings()
        self.last_checked = self.mppi.samples + 1
        t0 = time.perf_counter()
        base = self.warm_start(pose, v, w)
        noise = self.noise()
        controls = clip_controls(base[None] + noise, v, w, self.robot, self.dt)
        poses = rollout(pose, controls, self.dt)
        timings["generation"] += time.perf_counter() - t0

        t0 = time.perf_counter()
        first, reached = reach_goal(poses, self.knowledge.first_collision(poses), self.final_goal,
                                    self.goal_tolerance)
        timings["checking"] += time.perf_counter() - t0

        t0 = time.perf_counter()
        blocked = np.where(reached, 0.0, (poses.shape[1] - first) / poses.shape[1])
        critic = self.critics(poses, blocked)
        spread = max(float(critic.max() - critic.min()), 1e-12)
        cost = (critic - critic.min()) / spread + COLLISION_COST * blocked
        weights = np.exp(-(cost - cost.min()) / self.mppi.temperature)
        weights /= weights.sum()
        mean = clip_controls(np.tensordot(weights, controls, axes=1)[None], v, w, self.robot, self.dt)
        mean_poses = rollout(pose, mean, self.dt)
        timings["generation"] += time.perf_counter() - t0

        t0 = time.perf_counter()
        mean_first, mean_reached = reach_goal(mean_poses, self.knowledge.first_collision(mean_poses),
                                              self.final_goal, self.goal_tolerance)
        timings["checking"] += time.perf_counter() - t0

        self.last_checks.append(Checked(poses, first, reached))
        if mean_reached[0] or self._survives(mean_poses, mean_first)[0]:
            chosen, chosen_poses, keep = mean[0], mean_poses[0], int(mean_first[0])
            self.last_checks.append(Checked(mean_poses, mean_first, mean_reached, 0))
        else:
            alive = self._survives(poses, first) | reached
            if not alive.any():
                self.solution = self.solution_poses = None
                return None
            best = int(np.argmin(np.where(alive, cost, np.inf)))
            self.last_checks[-1].chosen = best
            chosen, chosen_poses, keep = controls[best], poses[best], int(first[best])
        self.solution, self.solution_poses = chosen, chosen_poses
        velocities = np.concatenate([[[float(v), float(w)]], chosen])  # (v, w) on arrival at each pose
        pictures = np.unique(np.linspace(0, len(poses) - 1, min(PICTURE_CANDIDATES, len(poses))).astype(int))
        return Plan(chosen_poses[:keep].copy(), velocities[:keep], poses[pictures], self.mppi.samples + 1)
