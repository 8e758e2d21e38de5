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
from depthnav.navigate.planners import LocalPlanner, wrap
from depthnav.navigate.route import Route
from depthnav.navigate.world import World
from depthnav.objects import SolidChecker

OUTCOMES = ("SUCCEEDED", "COLLISION", "STUCK", "TIMED_OUT")


@dataclass
class EpisodeResult:
    outcome: str
    time: float
    """Simulated seconds until the outcome."""
    path_length: float
    """Metres driven."""
    replannings: int
    trajectories_checked: int
    planning_seconds: float
    """Wall time spent planning, summed."""
    timings: dict[str, float] = field(default_factory=dict)
    """Planning time by part: inference, generation, checking (seconds, summed)."""
    path: np.ndarray | None = None
    """(T, 3) the robot's poses, when recorded."""
    candidates: list[np.ndarray] = field(default_factory=list)
    """Each replanning's candidate poses, when recorded."""
    shortest: float = float("nan")
    """Shortest path from start to goal with every object in place, metres (SPL's reference)."""
    global_replans: int = 0
    """Global replannings (the recovery, when enabled)."""
    route: np.ndarray | None = None
    """(K, 2) the global path followed last, when recorded."""
    rotations: int = 0
    """Turns in place towards a carrot far off the heading (the rotation shim)."""
    threads: int = 0
    """Intra-op threads of the model inference in the process that ran it (0: no model)."""
    plan_seconds: list[float] = field(default_factory=list)
    """Each replanning's planning time (inference + generation + checking, rendering apart), s."""


def run_episode(cfg: NavigateConfig, world: GenerateConfig, planner: LocalPlanner, renderer: Any,
                scene: World, route: Route, record: bool = False) -> EpisodeResult:
    """Drive from the scene's start towards its goal until an outcome.

    Args:
        world: the models' generation config (the robot's footprint and the pose step).
        renderer: renders the scene's own model (``render(None, pose)``).
        scene: the episode's world (solids, start, goal).
        route: what the planner aims at along the way.
    """
    dt = world.trajectory.pose_dt
    bumper = SolidChecker(world.robot.radius, 0.0, world.robot.height)
    goal = np.asarray(scene.goal, dtype=float)
    knowledge = planner.knowledge
    cartesian = knowledge.kind == "costmap"
    planner.stop_at_target = not scene.direct
    pose = np.array(scene.start, dtype=float)
    v = w = 0.0
    t = 0.0
    plan = None
    index = 0
    since_plan = since_check = 0.0
    stuck = StuckDetector(cfg.stuck_time, cfg.stuck_distance)
    stuck.add(0.0, pose)
    result = EpisodeResult("TIMED_OUT", 0.0, 0.0, 0, 0, 0.0, {"inference": 0.0, "generation": 0.0, "checking": 0.0})
    path = [pose.copy()]

    def replan() -> None:
        nonlocal plan, index, since_plan, since_check, t, v, w
        target = route.target(pose[:2])
        if planner.stop_at_target and cfg.planner.rotate_threshold > 0:
            # The rotation shim: a carrot far off the heading is faced by turning in place first
            # (the departure angles only reach max_angle either side of the heading).
            off = float(wrap(math.atan2(target[0][1] - pose[1], target[0][0] - pose[0]) - pose[2]))
            if abs(off) > cfg.planner.rotate_threshold:
                pose[2] += off
                t += abs(off) / world.robot.max_turn_rate
                v = w = 0.0
                result.rotations += 1
        started = time.perf_counter()
        depth = renderer.render(None, tuple(pose))
        knowledge.observe(depth, tuple(pose))
        planner.set_target(*target)
        plan = planner.plan(depth, tuple(pose), v, w)
        result.planning_seconds += time.perf_counter() - started
        result.replannings += 1
        result.trajectories_checked += planner.last_checked  # the checks of a failed replanning count too
        for key, value in planner.last_timings.items():
            result.timings[key] += value
        result.plan_seconds.append(sum(planner.last_timings.values()))
        if plan is not None and record:
            result.candidates.append(plan.candidates)
        index, since_plan, since_check = 0, 0.0, 0.0

    replan()
    while t < cfg.timeout:
        if plan is None or index >= len(plan.poses) - 1:
            if plan is None and cfg.recovery:
                pose[2] += cfg.recovery_turn  # rotate in place, plan a new global path, look again
                t += cfg.recovery_turn / world.robot.max_turn_rate
                route.replan(pose[:2])
                result.global_replans += 1
            elif plan is None:
                t += dt  # no safe candidate: stand still and look again
            if plan is None:
                v = w = 0.0
            replan()
            if plan is None:
                if stuck.add(t, pose):
                    return _finish(result, "STUCK", t, path, record, route)
                continue
        index += 1
        new_pose = plan.poses[index]
        result.path_length += float(np.hypot(*(new_pose[:2] - pose[:2])))
        pose = new_pose.copy()
        v, w = (float(x) for x in plan.velocities[index])
        t += dt
        since_plan += dt
        since_check += dt
        path.append(pose.copy())
        if bumper.check(pose[None], scene.solids)[0]:
            return _finish(result, "COLLISION", t, path, record, route)
        if np.hypot(*(goal - pose[:2])) <= cfg.goal_tolerance:
            return _finish(result, "SUCCEEDED", t, path, record, route)
        if stuck.add(t, pose):
            return _finish(result, "STUCK", t, path, record, route)
        if cartesian:
            if since_plan >= cfg.planner.cartesian_period - 1e-9:
                replan()
        elif index >= cfg.planner.perception_fraction * (len(plan.poses) - 1):
            replan()
        elif since_check >= cfg.planner.check_period - 1e-9:
            since_check = 0.0
            depth = renderer.render(None, tuple(pose))
            knowledge.observe(depth, tuple(pose))
            if knowledge.first_collision(plan.poses[index:][None])[0] < len(plan.poses) - index:
                replan()
    return _finish(result, "TIMED_OUT", t, path, record, route)


class StuckDetector:
    """STUCK: the robot moved less than ``distance`` metres over the last ``window`` seconds."""

    def __init__(self, window: float, distance: float) -> None:
        self.window, self.distance = window, distance
        self.times: list[float] = []
        self.points: list[np.ndarray] = []
        self.start = 0

    def add(self, t: float, pose: np.ndarray) -> bool:
        """Record the pose at time t; True when the robot is stuck."""
        self.times.append(t)
        self.points.append(np.array(pose[:2], dtype=float))
        while self.start + 1 < len(self.times) and self.times[self.start + 1] <= t - self.window:
            self.start += 1
        if self.times[self.start] > t - self.window + 1e-9:
            return False
        return float(np.hypot(*(self.points[-1] - self.points[self.start]))) < self.distance


def _finish(result: EpisodeResult, outcome: str, t: float, path: list[np.ndarray], record: bool,
            route: Route) -> EpisodeResult:
    result.outcome, result.time = outcome, t
    if record:
        result.path = np.stack(path)
        result.route = route.path
    return result
