"""One navigation episode: the robot follows its planner's trajectories through a barrel forest,
one pose every pose_dt, with the bumper (its true footprint against the barrels) checked at
every step. Outcomes: SUCCEEDED, COLLISION, STUCK, TIMED_OUT."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from depthnav.collision import WorldChecker
from depthnav.config import GenerateConfig, NavigateConfig, RobotConfig
from depthnav.navigate.planners import LocalPlanner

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


def run_episode(cfg: NavigateConfig, world: GenerateConfig, planner: LocalPlanner, renderer: Any,
                barrels: np.ndarray, record: bool = False) -> EpisodeResult:
    """Drive from the origin towards the goal until an outcome.

    Args:
        world: the models' generation config (the robot's footprint and the pose step).
        barrels: (n, 4) obstacles (x, y, radius, height), metres, world frame.
    """
    dt = world.trajectory.pose_dt
    bumper = WorldChecker(RobotConfig(**{**vars(world.robot), "safety_expansion": 0.0,
                                         "floor_tolerance": 0.0}))
    goal = np.asarray(cfg.forest.goal, dtype=float)
    knowledge = planner.knowledge
    cartesian = knowledge.kind == "costmap"
    pose = np.zeros(3)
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
        nonlocal plan, index, since_plan, since_check
        started = time.perf_counter()
        depth = renderer.render(barrels, tuple(pose))
        knowledge.observe(depth, tuple(pose))
        plan = planner.plan(depth, tuple(pose), v, w)
        result.planning_seconds += time.perf_counter() - started
        result.replannings += 1
        if plan is not None:
            result.trajectories_checked += plan.checked
            for key, value in plan.timings.items():
                result.timings[key] += value
            if record:
                result.candidates.append(plan.candidates)
        index, since_plan, since_check = 0, 0.0, 0.0

    replan()
    while t < cfg.timeout:
        if plan is None or index >= len(plan.poses) - 1:
            if plan is None and cfg.recovery:
                pose[2] += cfg.recovery_turn  # rotate in place, then look again
                t += cfg.recovery_turn / world.robot.max_turn_rate
            elif plan is None:
                t += dt  # no safe candidate: stand still and look again
            if plan is None:
                v = w = 0.0
            replan()
            if plan is None:
                if stuck.add(t, pose):
                    return _finish(result, "STUCK", t, path, record)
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
        if bumper.check(pose[None], barrels)[0]:
            return _finish(result, "COLLISION", t, path, record)
        if np.hypot(*(goal - pose[:2])) <= cfg.goal_tolerance:
            return _finish(result, "SUCCEEDED", t, path, record)
        if stuck.add(t, pose):
            return _finish(result, "STUCK", t, path, record)
        if cartesian:
            if since_plan >= cfg.planner.cartesian_period - 1e-9:
                replan()
        elif index >= cfg.planner.perception_fraction * (len(plan.poses) - 1):
            replan()
        elif since_check >= cfg.planner.check_period - 1e-9:
            since_check = 0.0
            depth = renderer.render(barrels, tuple(pose))
            knowledge.observe(depth, tuple(pose))
            if knowledge.collides(plan.poses[index:][None])[0].any():
                replan()
    return _finish(result, "TIMED_OUT", t, path, record)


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


def _finish(result: EpisodeResult, outcome: str, t: float, path: list[np.ndarray], record: bool) -> EpisodeResult:
    result.outcome, result.time = outcome, t
    if record:
        result.path = np.stack(path)
    return result
