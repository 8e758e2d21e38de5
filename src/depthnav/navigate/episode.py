"""One navigation episode: the robot follows its planner's trajectories through a world, one
pose every pose_dt, aiming at its route's target (the goal, or a carrot on the global path), with
the bumper (its true footprint against every solid, walls included) checked at every step.
Outcomes: SUCCEEDED, COLLISION, STUCK, TIMED_OUT."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.navigate.local import Plan, Planner, wrap
from depthnav.navigate.recovery import RECOVERY_BEHAVIOURS, Recoveries
from depthnav.navigate.routing.route import Route
from depthnav.navigate.geometry import World
from depthnav.objects import SolidChecker

OUTCOMES = ("SUCCEEDED", "COLLISION", "STUCK", "TIMED_OUT")

TIMING_PARTS = ("render", "mapping", "local", "inference", "generation", "checking", "fallback", "global",
                "simulation")
"""What an episode's clocks measure, seconds summed over the episode:

- sensing: ``render`` (the depth image, sensor noise included) and ``mapping`` (the knowledge's
  update from it: the cost map's marking and clearing, PiPS's image, the memory's insertion,
  and the seen global map's marking);
- local planning: ``local`` (the planner's whole ``plan`` call), of which ``inference`` (the
  model), ``generation`` (candidate trajectories) and ``checking`` (collision checks) are parts,
  and ``fallback`` the share of generation and checking spent in a learned planner's fallback
  stages; the rest of ``local`` is scoring;
- ``global``: the route (the global path's A* and string pulling at the start, on a period with
  the seen map and on recovery, the carrot and its line of sight every replanning);
- ``simulation``: moving the robot along its plan, the bumper check, the goal and stuck tests.
"""


@dataclass
class EpisodeResult:
    outcome: str
    time: float
    """Simulated seconds until the outcome."""
    path_length: float
    """Metres driven."""
    replannings: int
    trajectories_checked: int
    timings: dict[str, float] = field(default_factory=lambda: dict.fromkeys(TIMING_PARTS, 0.0))
    """Wall seconds by what they measure (:data:`TIMING_PARTS`), summed over the episode."""
    path: np.ndarray | None = None
    """(T, 3) the robot's poses, when recorded."""
    candidates: list[np.ndarray] = field(default_factory=list)
    """Each replanning's candidate poses, when recorded."""
    shortest: float = float("nan")
    """Shortest path from start to goal with every object in place, metres (SPL's reference)."""
    global_replans: int = 0
    """Global replannings after the first plan (on the seen map's period, and on recovery)."""
    global_plan_seconds: list[float] = field(default_factory=list)
    """Wall seconds of each global replanning."""
    recoveries: dict[str, int] = field(default_factory=lambda: dict.fromkeys(RECOVERY_BEHAVIOURS, 0))
    """Recovery behaviours run, by name (:data:`depthnav.navigate.recovery.RECOVERY_BEHAVIOURS`)."""
    recovery_seconds: dict[str, float] = field(default_factory=lambda: dict.fromkeys(RECOVERY_BEHAVIOURS, 0.0))
    """Simulated seconds spent in each recovery behaviour."""
    route: np.ndarray | None = None
    """(K, 2) the global path followed last, when recorded."""
    rotations: int = 0
    """Turns in place towards a carrot far off the heading (the rotation shim)."""
    threads: int = 0
    """Intra-op threads of the model inference in the process that ran it (0: no model)."""
    plan_seconds: list[float] = field(default_factory=list)
    """Each replanning's local planning time (the planner's whole ``plan`` call: inference,
    generation, checking and scoring; sensing and the route apart), seconds."""
    states: list[tuple[float, ...]] = field(default_factory=list)
    """Each replanning's (time s, x m, y m, heading rad, v m/s, w rad/s): where its image was
    taken and the speed its plan starts from (``record_states``)."""
    solids: np.ndarray | None = None
    """(n, 8) the episode's world (objects and walls), for ``RUN/states.h5``."""
    goal: np.ndarray | None = None
    """(2,) the episode's goal, metres."""
    warmup_seconds: float = 0.0
    """Wall seconds this process spent warming up compiled and scripted functions before this
    episode's clocks started (non-zero only on a process's first episode of a planner and
    knowledge mode), seconds."""


class _Drive:
    """The state of one episode as it runs: the robot's pose, speed and turn rate, its plan and
    the clocks of its replannings."""

    def __init__(self, cfg: NavigateConfig, embodiment: GenerateConfig, planner: Planner, renderer: Any,
                 scene: World, route: Route, record: bool, recorder: Any = None) -> None:
        self.cfg, self.planner, self.renderer, self.scene, self.route, self.record = (
            cfg, planner, renderer, scene, route, record)
        self.recorder = recorder
        """Gets every look, pose and replanning (:class:`depthnav.navigate.record.EpisodeRecorder`), or None."""
        self.robot, self.camera, self.dt = embodiment.robot, embodiment.camera, embodiment.trajectory.pose_dt
        self.bumper = SolidChecker(embodiment.robot.radius, 0.0, embodiment.robot.height)
        self.pose = np.array(scene.start, dtype=float)
        self.v = self.w = self.t = 0.0
        self.plan: Plan | None = None
        self.depth = np.zeros((embodiment.camera.height, embodiment.camera.width), np.float32)
        self.index = 0
        self.since_plan = self.since_check = 0.0
        self.result = EpisodeResult("TIMED_OUT", 0.0, 0.0, 0, 0)
        self.clocks = self.result.timings
        self.path = [self.pose.copy()]
        recovery = cfg.planner.recovery
        self.recoveries = Recoveries(recovery, cfg.planner) if recovery != "none" else None
        self.stuck = StuckDetector(cfg.stuck_time, cfg.stuck_distance)
        self.stuck.add(0.0, self.pose)
        if recorder is not None:
            recorder.moved(0.0, self.pose, 0.0, 0.0)

    def look(self) -> np.ndarray:
        """Render the depth image at the robot's pose and hand it to the planner's knowledge and
        the seen global map."""
        t0 = time.perf_counter()
        depth = self.renderer.render(None, tuple(self.pose))
        t1 = time.perf_counter()
        self.planner.knowledge.observe(depth, tuple(self.pose), t=self.t)
        self.route.observe(depth, tuple(self.pose), self.t)
        self.clocks["render"] += t1 - t0
        self.clocks["mapping"] += time.perf_counter() - t1
        self.depth = depth
        if self.recorder is not None:
            self.recorder.looked(self.t, self.pose, self.v, self.w, depth)
        return depth

    def turn(self, angle: float, look_every: float = 0.0) -> None:
        """Turn in place by ``angle`` radians at the robot's top turn rate, looking every
        ``look_every`` radians of it (0: not at all)."""
        steps = max(1, math.ceil(abs(angle) / look_every - 1e-9)) if look_every > 0 else 1
        for _ in range(steps):
            self.pose[2] += angle / steps
            self.t += abs(angle / steps) / self.robot.max_turn_rate
            if self.recorder is not None:
                self.recorder.moved(self.t, self.pose, 0.0, math.copysign(self.robot.max_turn_rate, angle))
            if look_every > 0:
                self.look()
        self.v = self.w = 0.0
        self.path.append(self.pose.copy())

    def face(self, target: np.ndarray) -> None:
        """The rotation shim: a target far off the heading is faced by turning in place first
        (the departure angles only reach max_angle either side of the heading)."""
        off = float(wrap(math.atan2(target[1] - self.pose[1], target[0] - self.pose[0]) - self.pose[2]))
        if abs(off) > self.cfg.planner.route.rotate_threshold:
            self.turn(off)
            self.result.rotations += 1

    def back_up(self, distance: float, speed: float) -> str | None:
        """Drive straight back ``distance`` metres at ``speed`` m/s, one pose every pose_dt,
        stopping before a pose the route's map shows occupied; COLLISION when the bumper hits."""
        step = speed * self.dt
        grid = self.route.grid
        for _ in range(max(1, math.ceil(distance / step - 1e-9))):
            back = self.pose - np.array([math.cos(self.pose[2]), math.sin(self.pose[2]), 0.0]) * step
            if grid is not None and not grid.is_free(back[:2]):
                break
            self.pose = back
            self.result.path_length += step
            self.t += self.dt
            self.path.append(self.pose.copy())
            if self.recorder is not None:
                self.recorder.moved(self.t, self.pose, -speed, 0.0)
            if self.bumper.check(self.pose[None], self.scene.solids)[0]:
                return "COLLISION"
        self.v = self.w = 0.0
        self.look()
        return None

    def global_replan(self) -> None:
        """Plan the global path again from here (timed as global planning, counted)."""
        t0 = time.perf_counter()
        if self.route.replan(self.pose[:2], self.t):
            self.result.global_replans += 1
        self.clocks["global"] += time.perf_counter() - t0

    def replan(self) -> None:
        """Aim at the route's target (planning the global path first when the seen map's period
        is due), look, and plan from the current state."""
        planner, result = self.planner, self.result
        if self.route.due(self.t):
            self.global_replan()
        t0 = time.perf_counter()
        target = self.route.target(self.pose[:2])
        self.clocks["global"] += time.perf_counter() - t0
        approach = self.cfg.planner.goal_approach
        if (planner.stop_at_target or approach) and self.cfg.planner.route.rotate_threshold > 0:
            self.face(target[0])
        depth = self.look()
        result.states.append((self.t, *(float(x) for x in self.pose), self.v, self.w))
        planner.set_target(*target)
        t0 = time.perf_counter()
        self.plan = planner.plan(depth, tuple(self.pose), self.v, self.w)
        local = time.perf_counter() - t0
        result.replannings += 1
        result.trajectories_checked += planner.last_checked  # the checks of a failed replanning count too
        for key, value in planner.last_timings.items():
            self.clocks[key] += value
        self.clocks["local"] += local
        result.plan_seconds.append(local)
        if self.plan is not None and self.record:
            result.candidates.append(self.plan.candidates)
        self.index, self.since_plan, self.since_check = 0, 0.0, 0.0
        if self.recorder is not None:
            self.recorder.replanned(self)

    def without_plan(self) -> str | None:
        """No safe candidate: plan the global path again at once on the seen map, else recover
        (the next behaviour) when enabled, else stand still a step; then look and plan again.
        The outcome a recovery ended the episode with, or STUCK when none is left."""
        self.v = self.w = 0.0
        if self.route.seen is not None and self.route.stale(self.pose[:2]):
            self.global_replan()
            self.replan()
            if self.plan is not None:
                return None
        if self.recoveries is None:
            self.t += self.dt
            self.replan()
            return None
        return self.recover()

    def recover(self) -> str | None:
        """Run the next recovery behaviour, plan the global path again and replan; STUCK when
        none is left, COLLISION when one hit something."""
        assert self.recoveries is not None
        if self.recoveries.exhausted:
            return "STUCK"
        outcome = self.recoveries.run_next(self)
        if outcome is not None:
            return outcome
        self.global_replan()
        self.stuck.reset(self.t, self.pose)
        self.replan()
        return None

    def step(self) -> None:
        """Move one pose along the plan."""
        assert self.plan is not None
        self.index += 1
        new_pose = self.plan.poses[self.index]
        self.result.path_length += float(np.hypot(*(new_pose[:2] - self.pose[:2])))
        self.pose = new_pose.copy()
        self.v, self.w = (float(x) for x in self.plan.velocities[self.index])
        self.t += self.dt
        self.since_plan += self.dt
        self.since_check += self.dt
        self.path.append(self.pose.copy())

    def advance(self, goal: np.ndarray) -> str | None:
        """One simulation step: move one pose, then the bumper, goal and stuck tests; the outcome
        they reach, or None to go on (a recovery runs first when the robot is stuck)."""
        self.step()
        if self.bumper.check(self.pose[None], self.scene.solids)[0]:
            return "COLLISION"
        if np.hypot(*(goal - self.pose[:2])) <= self.cfg.goal_tolerance:
            return "SUCCEEDED"
        if self.stuck.add(self.t, self.pose):
            return "STUCK" if self.recoveries is None else self.recover()
        return None

    def maybe_replan(self) -> None:
        """Cost-map planners replan every cartesian_period; perception-space planners at
        perception_fraction of the plan, or when a look every check_period shows it blocked."""
        cfg, plan = self.cfg.planner, self.plan
        if plan is None:  # a recovery (the robot was stuck) left it without one: the loop replans
            return
        if self.planner.knowledge.kind == "costmap":
            if self.since_plan >= cfg.cartesian_period - 1e-9:
                self.replan()
        elif self.index >= cfg.perception_fraction * (len(plan.poses) - 1):
            self.replan()
        elif self.since_check >= cfg.check_period - 1e-9:
            self.since_check = 0.0
            self.look()
            ahead = plan.poses[self.index:][None]
            if self.planner.knowledge.first_collision(ahead)[0] < len(plan.poses) - self.index:
                self.replan()

    def finish(self, outcome: str) -> EpisodeResult:
        result = self.result
        result.outcome, result.time = outcome, self.t
        result.global_plan_seconds = list(self.route.plan_seconds)
        if self.recoveries is not None:
            result.recoveries = dict(self.recoveries.counts)
            result.recovery_seconds = dict(self.recoveries.seconds)
        if self.record:
            result.path = np.stack(self.path)
            result.route = self.route.path
        return result


def run_episode(cfg: NavigateConfig, embodiment: GenerateConfig, planner: Planner, renderer: Any,
                scene: World, route: Route, record: bool = False, recorder: Any = None) -> EpisodeResult:
    """Drive from the scene's start towards its goal until an outcome.

    Args:
        embodiment: the models' generation config (the robot's footprint and the pose step).
        renderer: renders the scene's own model (``render(None, pose)``).
        scene: the episode's world (solids, start, goal).
        route: what the planner aims at along the way.
        recorder: gets every look, pose and replanning, for a ROS 2 recording (None: none).
    """
    goal = np.asarray(scene.goal, dtype=float)
    planner.stop_at_target = route.routed
    planner.goal_tolerance = cfg.goal_tolerance if cfg.planner.goal_approach else 0.0
    drive = _Drive(cfg, embodiment, planner, renderer, scene, route, record, recorder)
    drive.replan()
    while drive.t < cfg.timeout:
        if drive.plan is None or drive.index >= len(drive.plan.poses) - 1:
            outcome = drive.without_plan() if drive.plan is None else drive.replan()
            if outcome is not None:
                return drive.finish(outcome)
            if drive.plan is None:
                if drive.recoveries is None and drive.stuck.add(drive.t, drive.pose):
                    return drive.finish("STUCK")
                continue
        t0 = time.perf_counter()
        outcome = drive.advance(goal)
        drive.clocks["simulation"] += time.perf_counter() - t0
        if recorder is not None:  # outside the simulation's clock
            recorder.moved(drive.t, drive.pose, drive.v, drive.w)
        if outcome is not None:
            return drive.finish(outcome)
        drive.maybe_replan()
    return drive.finish("TIMED_OUT")


class StuckDetector:
    """STUCK: the robot moved less than ``distance`` metres over the last ``window`` seconds."""

    def __init__(self, window: float, distance: float) -> None:
        self.window, self.distance = window, distance
        self.times: list[float] = []
        self.points: list[np.ndarray] = []
        self.start = 0

    def reset(self, t: float, pose: np.ndarray) -> None:
        """Forget the poses so far and start again at ``pose`` at time ``t`` (after a recovery)."""
        self.times, self.points, self.start = [], [], 0
        self.add(t, pose)

    def add(self, t: float, pose: np.ndarray) -> bool:
        """Record the pose at time t; True when the robot is stuck."""
        self.times.append(t)
        self.points.append(np.array(pose[:2], dtype=float))
        while self.start + 1 < len(self.times) and self.times[self.start + 1] <= t - self.window:
            self.start += 1
        if self.times[self.start] > t - self.window + 1e-9:
            return False
        return float(np.hypot(*(self.points[-1] - self.points[self.start]))) < self.distance
