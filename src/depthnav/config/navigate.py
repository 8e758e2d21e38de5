"""The navigation stage's config: the world (barrel forest), the planners and the episode limits.

The robot, camera, trajectory family and labels are not here: they come from the model files
(the generation config each one carries), so the planners roll out exactly the trajectories and
see exactly the sensor the model was trained for.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from depthnav.config.loader import Point, Range, check_range, non_negative, positive
from depthnav.errors import ConfigError


@dataclass
class ForestConfig:
    """The barrel-forest world, in the robot's start frame (start at the origin, heading +x)."""

    world_x: Range = (-1.0, 9.0)
    """World extent along x, metres (10 m)."""
    world_y: Range = (-3.0, 3.0)
    """World extent along y, metres (6 m)."""
    goal: Point = (8.0, 0.0)
    """Goal position (x, y), metres: 8 m ahead."""
    spawn_x: Range = (1.5, 6.5)
    """Barrel centres' x range, metres (leaves start and goal clear)."""
    spawn_y: Range = (-2.5, 2.5)
    """Barrel centres' y range, metres."""
    dense_spawn_x: Range = (2.5, 5.5)
    """The denser forest's x range (the candidate-count sweep), metres."""
    dense_spawn_y: Range = (-1.5, 1.5)
    """The denser forest's y range, metres."""
    min_spacing: float = 1.0
    """Smallest distance between barrel centres, metres (the lab's harness)."""
    barrel_radius: float = 0.229
    """Barrel (trash can) radius, metres."""
    barrel_height: float = 0.737
    """Barrel height, metres."""
    max_attempts: int = 20000
    """Rejection-sampling draws per scene."""

    def validate(self, prefix: str) -> None:
        for name in ("world_x", "world_y", "spawn_x", "spawn_y", "dense_spawn_x", "dense_spawn_y"):
            check_range(self, name, prefix, positive=False)
        if not (self.world_x[0] < 0.0 < self.world_x[1] and self.world_y[0] < 0.0 < self.world_y[1]):
            raise ConfigError(f"{prefix}world_x and world_y must contain the start (0, 0) strictly inside; "
                              f"got x {list(self.world_x)}, y {list(self.world_y)}")
        for zone in ("spawn", "dense_spawn"):
            xs, ys = getattr(self, f"{zone}_x"), getattr(self, f"{zone}_y")
            if not (self.world_x[0] <= xs[0] and xs[1] <= self.world_x[1]
                    and self.world_y[0] <= ys[0] and ys[1] <= self.world_y[1]):
                raise ConfigError(f"{prefix}{zone}_x/{zone}_y (x {list(xs)}, y {list(ys)}) must lie inside the world")
        for name in ("min_spacing", "barrel_radius", "barrel_height", "max_attempts"):
            positive(self, name, prefix)
        gx, gy = self.goal
        if not (self.world_x[0] <= gx <= self.world_x[1] and self.world_y[0] <= gy <= self.world_y[1]):
            raise ConfigError(f"{prefix}goal ({gx}, {gy}) lies outside the world (x {list(self.world_x)}, "
                              f"y {list(self.world_y)}); move the goal or widen {prefix}world_x/world_y")


@dataclass
class PlannerConfig:
    """Candidate generation, collision knowledge, scoring and replanning of the local planners."""

    exhaustive_angles: int = 200
    """Departure angles the exhaustive planner checks every replanning."""
    dwa_speeds: int = 10
    """Linear speeds sampled in the dynamic window (dwa_speeds x dwa_turn_rates arcs)."""
    dwa_turn_rates: int = 20
    """Angular speeds sampled in the dynamic window."""
    dwa_window: float = 1.0
    """Time the acceleration limits act over to form the dynamic window, seconds."""
    dwa_horizon: float = 3.0
    """How far ahead each DWA arc is simulated, seconds (constant arcs curl into circles beyond)."""
    k: int = 5
    """Angles the learned planners take from the model."""
    sigma: float = 0.3
    """Std of the Gaussian goal bias, radians (unpublished in the paper)."""
    integration_dt: float = 0.05
    """RK4 step of the planners' trajectories, seconds (within 1 mm of the dataset's 0.01 s)."""
    min_free_distance: float = 0.5
    """A candidate survives when at least this much of it is collision-free, metres."""
    goal_heading: float = 1.0
    """Weight of |end heading - direction from the end to the goal|, per radian."""
    path_heading: float = 0.3
    """Weight of |end heading - the start-to-goal path's heading|, per radian."""
    path_distance: float = 0.3
    """Weight of the end point's distance from the start-to-goal line, per metre."""
    goal_distance: float = 1.0
    """Weight of the end point's distance to the goal, per metre."""
    obstacle: float = 3.0
    """Weight of the candidate's blocked share (0: free to its end, 1: blocked at once)."""
    cartesian_period: float = 1.0
    """Cost-map planners replan this often, seconds."""
    perception_fraction: float = 0.6
    """Perception-space planners replan once this share of the trajectory is done."""
    check_period: float = 0.5
    """How often perception-space planners look for a collision on the current trajectory, s."""
    costmap_resolution: float = 0.05
    """Cell side of the Cartesian cost map, metres."""

    def validate(self, prefix: str) -> None:
        for name in ("exhaustive_angles", "dwa_speeds", "dwa_turn_rates", "dwa_window", "dwa_horizon", "k", "sigma",
                     "integration_dt", "cartesian_period", "check_period", "costmap_resolution"):
            positive(self, name, prefix)
        for name in ("min_free_distance", "goal_heading", "path_heading", "path_distance", "goal_distance", "obstacle"):
            non_negative(self, name, prefix)
        if self.exhaustive_angles > 10_000 or self.dwa_speeds * self.dwa_turn_rates > 10_000:
            raise ConfigError(f"{prefix}exhaustive_angles and dwa_speeds x dwa_turn_rates must be at most 10000 "
                              "candidates per replanning")
        if self.integration_dt < 1e-3 or self.costmap_resolution < 0.005:
            raise ConfigError(f"{prefix}integration_dt must be >= 0.001 s and costmap_resolution >= 0.005 m "
                              "(finer ones only cost time and memory)")
        if not 0 < self.perception_fraction <= 1:
            raise ConfigError(f"{prefix}perception_fraction must be in (0, 1]; got {self.perception_fraction}")


@dataclass
class NavigateConfig:
    """Everything `depthnav navigate` needs."""

    scenes: int = 50
    """Scenes per barrel count."""
    barrels: list[int] = field(default_factory=lambda: [3, 5, 7])
    """Barrel counts."""
    seed: int = 0
    """Run seed; scene s of count n draws from (seed, n, s)."""
    goal_tolerance: float = 0.3
    """SUCCEEDED within this distance of the goal, metres."""
    timeout: float = 120.0
    """TIMED_OUT after this long, seconds."""
    stuck_time: float = 5.0
    """STUCK when the robot moved less than stuck_distance in this long, seconds."""
    stuck_distance: float = 0.05
    """See stuck_time, metres."""
    recovery: bool = False
    """Rotate in place when no candidate survives (off in the paper)."""
    recovery_turn: float = 0.6
    """Rotation of one recovery, radians."""
    renderer: Literal["gl", "raycast"] = "gl"
    """Depth renderer, as for generate: MuJoCo's offscreen OpenGL, or mj_multiRay ray casting."""
    forest: ForestConfig = field(default_factory=ForestConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)

    def validate(self) -> None:
        positive(self, "scenes", "")
        non_negative(self, "seed", "")
        if self.recovery:
            positive(self, "recovery_turn", "")
        if self.scenes > 1_000_000:
            raise ConfigError(f"scenes ({self.scenes}) must be at most 1,000,000 per barrel count")
        for name in ("goal_tolerance", "timeout", "stuck_time", "stuck_distance"):
            positive(self, name, "")
        if not self.barrels or any(b < 0 for b in self.barrels):
            raise ConfigError(f"barrels must be a non-empty list of counts >= 0; got {self.barrels}")
        self.forest.validate("forest.")
        gx, gy = self.forest.goal
        if (gx * gx + gy * gy) ** 0.5 <= self.goal_tolerance:
            raise ConfigError(f"the goal ({gx}, {gy}) is within goal_tolerance ({self.goal_tolerance} m) of the "
                              "start: every episode would succeed at once; move forest.goal or lower goal_tolerance")
        self.planner.validate("planner.")
