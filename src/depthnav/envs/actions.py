"""The two action spaces and the plan each action becomes.

- ``angle``: ``Discrete(n_angles)``, the paper's action space. Action i is departure angle i of
  the model's trajectory family (``trajectory.n_angles`` angles over [-max_angle, max_angle]),
  rolled out from the current (v, w) exactly as the learned planners roll out their candidates
  (the compiled integrator at ``planner.integration_dt``), executed unchecked: a trajectory into
  an obstacle ends in COLLISION. Where the planners follow a carrot on a global path (every world
  but the forest), it ends where it comes closest to the carrot (after at least
  ``planner.score.min_free_distance`` of it), as their plans do.
- ``velocity``: ``Box([0, -max_turn_rate], [max_speed, max_turn_rate])``, a command (v m/s,
  w rad/s) reached from the current (v, w) under the robot's acceleration limits and held for
  the trajectory family's horizon (MPPI's control clipping and exact unicycle arcs).

Either is followed until navigate's next replanning: for perception knowledge at
``planner.perception_fraction`` of the plan or when a look (every ``planner.check_period``)
shows it blocked, for a cost map every ``planner.cartesian_period``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from gymnasium import spaces

from depthnav.envs.loop import Request
from depthnav.envs.settings import EnvSettings
from depthnav.errors import DepthnavError
from depthnav.navigate.geometry import to_world
from depthnav.navigate.local import Plan
from depthnav.navigate.local.base import arc_lengths
from depthnav.navigate.local.mppi import clip_controls, rollout
from depthnav.trajectory import departure_angles, initial_state, integrate


class Family:
    """The departure-angle family the planners generate: robot-frame rollouts from (v, w)."""

    def __init__(self, settings: EnvSettings) -> None:
        embodiment = settings.embodiment
        self.robot, traj = embodiment.robot, embodiment.trajectory
        self.traj = dataclasses.replace(traj, integration_dt=settings.nav.planner.integration_dt)
        self.angles = departure_angles(traj)

    def local(self, v: float, w: float, index: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """((A, P, 3) robot-frame poses, (A, P, 2) (v, w)) of every angle (or of angle ``index``
        alone, A = 1) from speed ``v`` m/s and turn rate ``w`` rad/s."""
        angles = self.angles if index is None else self.angles[[index]]
        state0 = initial_state(self.traj, len(angles))
        state0[:, 3], state0[:, 4] = v, w
        states = integrate(self.traj, self.robot, angles, state0)
        return states[..., :3], states[..., 3:5]


def action_space(settings: EnvSettings) -> spaces.Space:
    """``Discrete(n_angles)`` or the (v, w) Box within the robot's limits."""
    if settings.env.action == "angle":
        return spaces.Discrete(settings.embodiment.trajectory.n_angles)
    robot = settings.embodiment.robot
    return spaces.Box(np.array([0.0, -robot.max_turn_rate], np.float32),
                      np.array([robot.max_speed, robot.max_turn_rate], np.float32), dtype=np.float32)


def _angle_index(action: Any, n: int) -> int:
    value = np.asarray(action)
    if value.size != 1 or value.dtype.kind not in "iu":
        raise DepthnavError(f"action {action!r} is outside Discrete({n}): give one departure angle index, an int in "
                            f"0..{n - 1}")
    index = int(value.reshape(()))
    if not 0 <= index < n:
        raise DepthnavError(f"action {index} is outside Discrete({n}): give an int in 0..{n - 1}")
    return index


def _command(action: Any, space: spaces.Box) -> tuple[float, float]:
    try:
        value = np.asarray(action, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        value = np.zeros(0)
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    if value.shape != (2,) or not np.isfinite(value).all() or (value.astype(np.float32) < space.low).any() \
            or (value.astype(np.float32) > space.high).any():
        raise DepthnavError(f"action {action!r} is outside the velocity space: give (v, w) with v in "
                            f"[{low[0]:g}, {high[0]:g}] m/s and w in [{low[1]:g}, {high[1]:g}] rad/s")
    return float(np.clip(value[0], low[0], high[0])), float(np.clip(value[1], low[1], high[1]))


class ActionPlans:
    """Turns an action of the environment's space into the plan the loop follows."""

    def __init__(self, settings: EnvSettings, space: spaces.Space) -> None:
        self.settings, self.space = settings, space
        self.family = Family(settings)
        traj = settings.embodiment.trajectory
        self.steps = int(round(traj.horizon / traj.pose_dt))
        self.dt = traj.pose_dt

    def plan(self, action: Any, request: Request) -> Plan:
        """The plan of ``action`` from the state of ``request``; a one-line DepthnavError for an
        action outside the space."""
        if isinstance(self.space, spaces.Discrete):
            return self._angle(_angle_index(action, int(self.space.n)), request)
        assert isinstance(self.space, spaces.Box)
        return self._velocity(*_command(action, self.space), request)

    def _angle(self, index: int, request: Request) -> Plan:
        local, velocities = self.family.local(request.v, request.w, index)
        poses = to_world(local, request.pose)
        end = poses.shape[1] - 1
        if request.stop_at_target:  # as the sampling planners end a plan that follows a carrot
            run = arc_lengths(poses)[0]
            gap = np.linalg.norm(poses[0, :, :2] - request.target[0], axis=-1)
            least = int(np.searchsorted(run, self.settings.nav.planner.score.min_free_distance))
            end = max(int(np.argmin(gap)), least, 1)
        return Plan(poses[0, :end + 1], velocities[0, :end + 1], poses, 0)

    def _velocity(self, v: float, w: float, request: Request) -> Plan:
        robot = self.settings.embodiment.robot
        controls = clip_controls(np.tile([v, w], (1, self.steps, 1)), request.v, request.w, robot, self.dt)
        poses = rollout(request.pose, controls, self.dt)
        velocities = np.concatenate([[[request.v, request.w]], controls[0]])
        return Plan(poses[0], velocities, poses, 0)
