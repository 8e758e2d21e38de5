"""The expert's labels of a state, for imitation learners: for every departure angle of the
action space, rolled out from the state's (v, w) as the ``angle`` actions are, how far the robot
gets before its first collision with the true world (the world checker: the robot's checked
cylinder against every solid, walls included; the dataset's world labels,
:func:`depthnav.labels.label_from_collisions`), and whether that reaches the labels' threshold
(``labels.collision_free_threshold``, the collision-free head's target).

The rollouts go a stretch of :data:`CHUNK_POSES` poses at a time and stop for the angles that
have collided (the integrator's state is all it carries, so a rollout in stretches is the same
rollout, bit for bit). The dataset's own labels (``generate``, ``generate --from-run``) roll the
family out at ``trajectory.integration_dt`` (0.01 s); these at ``planner.integration_dt``
(0.05 s), the trajectories the actions follow.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from depthnav.collision import checked_radius
from depthnav.envs.actions import Family
from depthnav.envs.settings import EnvSettings
from depthnav.labels import collision_free, label_from_collisions
from depthnav.navigate.geometry import to_world
from depthnav.objects import SolidChecker
from depthnav.trajectory import initial_state, integrate

CHUNK_POSES = 20
"""Poses rolled out per stretch before the angles that have collided are dropped."""


class Expert:
    """The world checker's labels of every angle at a state."""

    def __init__(self, settings: EnvSettings) -> None:
        robot = settings.embodiment.robot
        self.family = Family(settings)
        traj = self.family.traj
        self.poses = int(round(traj.horizon / traj.pose_dt)) + 1
        self.stretch = dataclasses.replace(traj, horizon=CHUNK_POSES * traj.pose_dt)
        self.checker = SolidChecker(checked_radius(robot), robot.floor_tolerance, robot.height)
        self.threshold = settings.embodiment.labels.collision_free_threshold
        self._rest: np.ndarray | None = None

    def rollout(self, solids: np.ndarray, pose: tuple[float, float, float], v: float,
                w: float) -> tuple[np.ndarray, np.ndarray]:
        """((A, P, 3) robot-frame poses, (A, P) bool collides) of every angle from (v, w) at world
        ``pose``; poses after an angle's first collision are left at zero and marked colliding."""
        angles, n, p = self.family.angles, len(self.family.angles), self.poses
        local = np.zeros((n, p, 3))
        collides = np.ones((n, p), bool)
        state = initial_state(self.family.traj, n)
        state[:, 3], state[:, 4] = v, w
        alive = np.arange(n)
        start = 0
        while len(alive) and start < p - 1:
            stretch = integrate(self.stretch, self.family.robot, angles[alive], state[alive])
            steps = min(CHUNK_POSES, p - 1 - start)
            first = start == 0
            part = stretch[:, (0 if first else 1):steps + 1, :3]
            at = slice(start if first else start + 1, start + steps + 1)
            local[alive, at] = part
            hit = self.checker.check(to_world(part, pose), solids)
            collides[alive, at] = np.logical_or.accumulate(hit, axis=1)
            state[alive] = stretch[:, steps]
            alive = alive[~hit.any(axis=1)]
            start += steps
        return local, collides

    def labels(self, solids: np.ndarray, pose: tuple[float, float, float], v: float,
               w: float) -> tuple[np.ndarray, np.ndarray]:
        """((A,) float32 metres from the robot to each angle's last free pose, (A,) bool
        collision-free) at world ``pose`` with speed ``v`` and turn rate ``w``, against the
        world's ``solids`` (n, 8). From rest (every episode's start, after a turn in place) the
        family is always the same one, rolled out once."""
        if v == 0.0 and w == 0.0:
            if self._rest is None:
                self._rest = self.family.local(0.0, 0.0)[0]
            local = self._rest
            collides = np.logical_or.accumulate(self.checker.check(to_world(local, pose), solids), axis=1)
        else:
            local, collides = self.rollout(solids, pose, v, w)
        distance = label_from_collisions(collides, local).distance
        return distance, collision_free(distance, self.threshold)
