"""The samples of a from-run file (``depthnav generate --from-run``): one recorded state of a
navigate run -> the robot-frame scene, its depth image and both checkers' labels of the
departure angles rolled out from the recorded speed and turn rate.

Sample i is the state ``source[i]`` of the run: its world pose (optionally jittered, see
:func:`start_pose`), its (v, w) and its episode's world solids. The solids are moved into the
robot frame of that pose (x forward, y left, origin at the base centre), so the image is
rendered from the origin exactly as a mixed-family sample is, and the trajectories are the
family integrated from (v, w) (:func:`rollout_poses`, what the sampling planners do), checked
by PiPS against the clean image and by :class:`~depthnav.objects.SolidChecker` against the
solids. Everything sample i holds depends on (seed, split, i) and the run alone, so the file
does not depend on the number of workers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from depthnav import rng as streams
from depthnav.collision import PerceptionChecker, checked_radius
from depthnav.config import GenerateConfig, RobotConfig, TrajectoryConfig, from_dict
from depthnav.config.noise import resolve_noise
from depthnav.dataset import (FROM_RUN_VERSION, OBJECT_INDEX, SOLIDS, STATE_SOURCE, STATE_VELOCITY, STATE_WORLD_POSE,
                              pad_solids, per_sample_keys)
from depthnav.generate.partial import PartialRun
from depthnav.generate.blocks import STAGES, make_block
from depthnav.generate.stage import BlockWorker
from depthnav.noise import SensorNoise
from depthnav.objects import BOX, KIND, SOLID_COLUMNS, YAW, SolidChecker, X, Y
from depthnav.sensor import DepthRenderer, make_renderer
from depthnav.trajectory import departure_angles, initial_state, integrate

JITTER_TRIES = 8
"""Draws of a jittered pose before the recorded pose is used (each drawn one collided)."""


def to_robot_frame(solids: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """(m, 8) world-frame solids seen from the robot at world ``pose`` (x, y, heading): positions
    rotated by -heading about the pose, box yaws less the heading (wrapped into [-pi, pi) only
    when outside it, so the pose (0, 0, 0) leaves every value as it is)."""
    x, y, heading = (float(v) for v in pose)
    c, s = math.cos(heading), math.sin(heading)
    out = np.array(solids, dtype=np.float64).reshape(-1, len(SOLID_COLUMNS))
    dx, dy = out[:, X] - x, out[:, Y] - y
    out[:, X] = c * dx + s * dy
    out[:, Y] = -s * dx + c * dy
    boxes = out[:, KIND] == BOX
    yaw = out[boxes, YAW] - heading
    out[boxes, YAW] = np.where(np.abs(yaw) > math.pi, (yaw + math.pi) % (2 * math.pi) - math.pi, yaw)
    return out


def rollout_poses(trajectory: TrajectoryConfig, robot: RobotConfig, velocity: np.ndarray) -> np.ndarray:
    """(A, P, 3) the departure-angle family from speed and turn rate ``velocity`` (v m/s, w rad/s)
    at the origin, heading 0: ``integrate`` from ``initial_state`` with its v and w replaced, as
    the sampling planners roll out their candidates. (0, 0) gives the file's at-rest family."""
    state0 = initial_state(trajectory, trajectory.n_angles)
    state0[:, 3], state0[:, 4] = float(velocity[0]), float(velocity[1])
    return integrate(trajectory, robot, departure_angles(trajectory), state0)[..., :3]


@dataclass
class RunSamples:
    """What every worker needs of the run's selected states (all small)."""

    source: np.ndarray
    """(N, 2) int64 (episode, state index in states.h5) of each sample."""
    pose: np.ndarray
    """(N, 3) the recorded world pose of each sample, before any jitter."""
    velocity: np.ndarray
    """(N, 2) the recorded (v, w) of each sample."""
    world: np.ndarray
    """(N,) int64 each sample's row of ``solid_offsets`` (its episode's row in states.h5)."""
    solids: np.ndarray
    """(M, 8) every episode's world solids, as in states.h5."""
    solid_offsets: np.ndarray
    """(E + 1,) episode e's solids are ``solids[solid_offsets[e]:solid_offsets[e + 1]]``."""
    jitter: tuple[float, float, float] | None
    """Std of the pose jitter (x m, y m, heading rad), or None."""

    def world_solids(self, index: int) -> np.ndarray:
        """(m, 8) the world of sample ``index``, world frame."""
        e = int(self.world[index])
        return self.solids[self.solid_offsets[e]:self.solid_offsets[e + 1]]

    def counts(self) -> tuple[int, int, int]:
        """(most solids, most boxes, most cylinders) in one selected world."""
        worlds = [self.solids[a:b] for a, b in zip(self.solid_offsets[:-1], self.solid_offsets[1:])]
        used = [worlds[e] for e in np.unique(self.world)]
        boxes = [int((w[:, KIND] == BOX).sum()) for w in used]
        return max(len(w) for w in used), max(boxes), max(len(w) - b for w, b in zip(used, boxes))


def start_pose(samples: RunSamples, index: int, seed: int, split: str, checker: SolidChecker) -> np.ndarray:
    """(3,) the world pose sample ``index`` is seen from: the recorded pose plus a normal draw of
    std ``samples.jitter`` from the ``generate/jitter`` stream at (split, index), redrawn while
    the robot's footprint there collides with the world, JITTER_TRIES times at most, after which
    the recorded pose is used."""
    recorded = samples.pose[index]
    if samples.jitter is None:
        return recorded.copy()
    rng = streams.generator("generate/jitter", seed, streams.STREAMS[f"scene/{split}"].tag, index)
    world, std = samples.world_solids(index), np.asarray(samples.jitter)
    for _ in range(JITTER_TRIES):
        pose = recorded + std * rng.standard_normal(3)
        if not checker.check(pose[None], world)[0]:
            return pose
    return recorded.copy()


class FromRunGenerator:
    """One process's maker of from-run blocks (the interface of
    :class:`~depthnav.generate.stage.SampleGenerator`: ``block`` and ``timings``; the ``scene``
    time is the pose, its jitter, the change of frame and the rollout)."""

    def __init__(self, cfg: GenerateConfig, samples: RunSamples, mixed_objects: int) -> None:
        """Args:
            mixed_objects: slots of the gl and raycast model (5 boxes and 1 cylinder each).
        """
        self.cfg, self.samples = cfg, samples
        self.renderer: DepthRenderer = make_renderer(cfg.renderer, cfg.robot, cfg.camera, 0,
                                                     mixed_objects=mixed_objects)
        radius = checked_radius(cfg.robot)
        self.world = SolidChecker(radius, cfg.robot.floor_tolerance, cfg.robot.height)
        self.start = SolidChecker(radius, cfg.robot.floor_tolerance, cfg.robot.height)
        self.solid_slots = samples.counts()[0]
        noise = resolve_noise(cfg.noise, "noise")
        self.noise = SensorNoise(noise, cfg.camera, "generate/noise", cfg.seed) if noise.active else None
        self.timings = dict.fromkeys(STAGES, 0.0)

    def scene(self, index: int) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """(robot-frame solids (m, 8), trajectories (A, P, 3), stored per-sample arrays) of sample
        ``index``: its (jittered) world pose, its world moved into that frame, the family rolled
        out from its recorded (v, w)."""
        cfg, samples = self.cfg, self.samples
        pose = start_pose(samples, index, cfg.seed, cfg.split, self.start)
        solids = to_robot_frame(samples.world_solids(index), pose)
        poses = rollout_poses(cfg.trajectory, cfg.robot, samples.velocity[index])
        padded, owner = pad_solids(solids, np.arange(len(solids)), self.solid_slots)
        return solids, poses, {SOLIDS: padded, OBJECT_INDEX: owner, STATE_VELOCITY: samples.velocity[index],
                               STATE_WORLD_POSE: pose, STATE_SOURCE: samples.source[index]}

    def perception(self, poses: np.ndarray) -> PerceptionChecker:
        """PiPS of this sample's own trajectories (not precomputed: they differ per sample)."""
        return PerceptionChecker(poses, self.cfg.robot, self.cfg.camera, self.cfg.labels)

    def block(self, block: int) -> dict[str, np.ndarray]:
        """The arrays of one block: encoded depth chunks, per-sample arrays and block stats."""
        return make_block(self, block, per_sample_keys("mixed", FROM_RUN_VERSION), self.scene, self.perception)


def from_run_worker(config_yaml: str, root: str, samples: RunSamples, mixed_objects: int) -> BlockWorker:
    """The task factory every worker process calls once: its renderer, checkers and part writer."""
    cfg = from_dict(GenerateConfig, yaml.safe_load(config_yaml))
    return BlockWorker(FromRunGenerator(cfg, samples, mixed_objects), PartialRun(Path(root)))
