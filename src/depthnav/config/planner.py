"""The local and global planners' config: one section per part, each planner built from its own.

``planner.score`` holds the critics' weights that every sampling planner and MPPI share;
``planner.exhaustive``, ``planner.dwa``, ``planner.learned`` and ``planner.mppi`` are each one
planner family's own; ``planner.costmap`` is the Cartesian knowledge and ``planner.route`` the
global planner and its carrot. The replanning cadence stays at the top of ``planner``.

The flat keys of depthnav 0.x (``planner.k``, ``planner.mppi_samples``, ...) are refused with one
line naming the key that replaced them (:data:`RENAMED`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

from depthnav.config.loader import non_negative, positive
from depthnav.errors import ConfigError


@dataclass
class ScoreConfig:
    """The critics' weights (lower total cost is better) and the survival rule of a candidate."""

    goal_heading: float = 1.0
    """Weight of |heading - direction from the scored pose to the target|, per radian."""
    path_heading: float = 0.3
    """Weight of |heading - the global path segment's heading|, per radian (sampling planners)."""
    path_distance: float = 0.3
    """Weight of the scored poses' mean distance from the path segment's line, per metre."""
    goal_distance: float = 1.0
    """Weight of the scored pose's distance to the target, per metre."""
    obstacle: float = 3.0
    """Weight of the candidate's blocked share (0: free to its end, 1: blocked at once)."""
    min_free_distance: float = 0.5
    """A candidate survives when at least this much of it is collision-free, metres."""

    def validate(self, prefix: str) -> None:
        for name in ("goal_heading", "path_heading", "path_distance", "goal_distance", "obstacle",
                     "min_free_distance"):
            non_negative(self, name, prefix)


@dataclass
class ExhaustiveConfig:
    """The exhaustive planner: a dense fan of departure angles, every one checked."""

    angles: int = 200
    """Departure angles checked every replanning."""

    def validate(self, prefix: str) -> None:
        positive(self, "angles", prefix)
        if self.angles > 10_000:
            raise ConfigError(f"{prefix}angles must be at most 10000 candidates per replanning")


@dataclass
class DWAConfig:
    """The dynamic window approach: constant (v, w) arcs inside the reachable window."""

    speeds: int = 10
    """Linear speeds sampled in the dynamic window (speeds x turn_rates arcs)."""
    turn_rates: int = 20
    """Angular speeds sampled in the dynamic window."""
    window: float = 1.0
    """Time the acceleration limits act over to form the dynamic window, seconds."""
    horizon: float = 3.0
    """How far ahead each arc is simulated, seconds (constant arcs curl into circles beyond)."""

    def validate(self, prefix: str) -> None:
        for name in ("speeds", "turn_rates", "window", "horizon"):
            positive(self, name, prefix)
        if self.speeds * self.turn_rates > 10_000:
            raise ConfigError(f"{prefix}speeds x turn_rates must be at most 10000 candidates per replanning")


@dataclass
class LearnedConfig:
    """The learned planners: the model's most confident angles, checked."""

    k: int = 5
    """Angles taken from the model (``navigate --k`` sweeps it without changing this default)."""
    fallback: Literal["none", "widen", "exhaustive"] = "none"
    """When every learned candidate is rejected: none (the paper's table), widen (the next k most
    confident angles, then the next, then the exhaustive family) or exhaustive (that family at
    once); the extra checks are counted."""
    sigma: float = 0.3
    """Std of the Gaussian goal bias, radians (unpublished in the paper)."""

    def validate(self, prefix: str) -> None:
        positive(self, "k", prefix)
        positive(self, "sigma", prefix)


@dataclass
class MPPIConfig:
    """Model predictive path integral control (Nav2's MPPI is its best-known implementation)."""

    samples: int = 1000
    """Control sequences sampled per replanning (its check count; Nav2's default batch)."""
    horizon: float = 2.8
    """How far ahead the sequences are rolled out, seconds (Nav2: 56 steps of 0.05 s)."""
    noise_v: float = 0.2
    """Std of the linear-speed perturbations, m/s."""
    noise_w: float = 0.4
    """Std of the turn-rate perturbations, rad/s."""
    temperature: float = 0.03
    """Softmax temperature of the averaging. The costs are normalised to [0, 1] first, so Nav2's
    0.3 (on its unnormalised critics) weighs the samples almost evenly here: the robot then crept
    at about 0.2 m/s (33 s against 15 s for 8 m); 0.03 drives at the others' speed."""

    def validate(self, prefix: str) -> None:
        for name in ("samples", "horizon", "noise_v", "noise_w", "temperature"):
            positive(self, name, prefix)
        if self.samples > 10_000 or self.horizon > 30:
            raise ConfigError(f"{prefix}samples must be at most 10000 per replanning and horizon at most 30 s")


@dataclass
class CostmapConfig:
    """The Cartesian cost map: every obstacle point seen, inflated by the checked radius."""

    resolution: float = 0.05
    """Cell side, metres."""
    obstacle_range: float = 5.0
    """Points farther than this (z-depth from the camera) are not marked, metres (Nav2's
    obstacle_max_range; 5 m: the whole sensor range, as the paper's setup)."""
    min_height: float = 0.0
    """Points are marked from max(robot.floor_tolerance, this) above the floor, metres: raise it
    (Nav2 configurations use 0.05-0.1 m) so a noisy sensor's floor is not mapped as obstacles."""

    def validate(self, prefix: str) -> None:
        positive(self, "resolution", prefix)
        positive(self, "obstacle_range", prefix)
        non_negative(self, "min_height", prefix)
        if self.resolution < 0.005:
            raise ConfigError(f"{prefix}resolution must be >= 0.005 m (finer ones only cost time and memory)")


@dataclass
class RouteConfig:
    """The global planner on the known map, and the carrot the local planners chase along it."""

    lookahead: float = 2.0
    """Distance along the global path from the robot's nearest path point to its carrot, metres;
    the barrel forest's path is the straight line to the goal and its carrot the goal itself."""
    resolution: float = 0.05
    """Cell side of the global planner's occupancy grid, metres."""
    rotate_threshold: float = 1.0
    """Following a global path, the robot first turns in place to face a carrot more than this
    far off its heading, radians (as Nav2's rotation shim does); 0 turns it off. Never in the
    barrel forest, whose target is the goal ahead."""
    clearance: float = 0.2
    """The global path keeps this much more than the robot's checked radius from the walls,
    metres (SPL's shortest path does not: it is the tightest a robot of that size can drive)."""

    def validate(self, prefix: str) -> None:
        positive(self, "lookahead", prefix)
        positive(self, "resolution", prefix)
        non_negative(self, "rotate_threshold", prefix)
        non_negative(self, "clearance", prefix)
        if self.resolution < 0.01 or self.lookahead > 100:
            raise ConfigError(f"{prefix}resolution must be >= 0.01 m and lookahead <= 100 m")


@dataclass
class PlannerConfig:
    """Every planner's section, and when they replan."""

    RENAMED: ClassVar[dict[str, str]] = {
        "exhaustive_angles": "exhaustive.angles", "dwa_speeds": "dwa.speeds", "dwa_turn_rates": "dwa.turn_rates",
        "dwa_window": "dwa.window", "dwa_horizon": "dwa.horizon", "k": "learned.k", "fallback": "learned.fallback",
        "sigma": "learned.sigma", "min_free_distance": "score.min_free_distance",
        "goal_heading": "score.goal_heading", "path_heading": "score.path_heading",
        "path_distance": "score.path_distance", "goal_distance": "score.goal_distance", "obstacle": "score.obstacle",
        "costmap_resolution": "costmap.resolution", "costmap_obstacle_range": "costmap.obstacle_range",
        "costmap_min_height": "costmap.min_height", "mppi_samples": "mppi.samples", "mppi_horizon": "mppi.horizon",
        "mppi_noise_v": "mppi.noise_v", "mppi_noise_w": "mppi.noise_w", "mppi_temperature": "mppi.temperature",
        "lookahead": "route.lookahead", "global_resolution": "route.resolution",
        "rotate_threshold": "route.rotate_threshold", "path_clearance": "route.clearance"}
    """The flat keys of depthnav 0.x and the nested keys that replaced them."""

    integration_dt: float = 0.05
    """RK4 step of the planners' trajectories, seconds (within 1 mm of the dataset's 0.01 s)."""
    cartesian_period: float = 1.0
    """Cost-map planners replan this often, seconds."""
    perception_fraction: float = 0.6
    """Perception-space planners replan once this share of the trajectory is done."""
    check_period: float = 0.5
    """How often perception-space planners look for a collision on the current trajectory, s."""
    score: ScoreConfig = field(default_factory=ScoreConfig)
    exhaustive: ExhaustiveConfig = field(default_factory=ExhaustiveConfig)
    dwa: DWAConfig = field(default_factory=DWAConfig)
    learned: LearnedConfig = field(default_factory=LearnedConfig)
    mppi: MPPIConfig = field(default_factory=MPPIConfig)
    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    route: RouteConfig = field(default_factory=RouteConfig)

    def validate(self, prefix: str) -> None:
        for name in ("integration_dt", "cartesian_period", "check_period"):
            positive(self, name, prefix)
        if self.integration_dt < 1e-3:
            raise ConfigError(f"{prefix}integration_dt must be >= 0.001 s (finer ones only cost time)")
        if not 0 < self.perception_fraction <= 1:
            raise ConfigError(f"{prefix}perception_fraction must be in (0, 1]; got {self.perception_fraction}")
        for name in ("score", "exhaustive", "dwa", "learned", "mppi", "costmap", "route"):
            getattr(self, name).validate(f"{prefix}{name}.")
