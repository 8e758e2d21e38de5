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
    clearing_range: float = 0.0
    """Ray-traced clearing (Nav2's obstacle layer): the cells each pixel's ray crosses before its
    return, up to this far from the camera, are cleared; a ray with no return clears to this
    range. 0 (the default, the paper's setting): nothing is ever cleared. Nav2's
    raytrace_max_range is 3.0 m. Cells keep 16 height bins across the marking band and a ray
    clears only the bins it passes through (a table top or a low box is not cleared by rays
    under or over it); rays stop at the returns beside them and never clear what this image
    marks (the rules in :mod:`depthnav.navigate.costmap_kernels`)."""

    def validate(self, prefix: str) -> None:
        positive(self, "resolution", prefix)
        positive(self, "obstacle_range", prefix)
        non_negative(self, "min_height", prefix)
        non_negative(self, "clearing_range", prefix)
        if self.clearing_range > 100:
            raise ConfigError(f"{prefix}clearing_range must be at most 100 m; got {self.clearing_range}")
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
    replan_period: float = 1.0
    """With ``planner.global_map: seen``, the global path is planned again this often, simulated
    seconds (Nav2's planner server: 1 Hz), and at once when the local planner finds no candidate."""

    def validate(self, prefix: str) -> None:
        positive(self, "lookahead", prefix)
        positive(self, "replan_period", prefix)
        positive(self, "resolution", prefix)
        non_negative(self, "rotate_threshold", prefix)
        non_negative(self, "clearance", prefix)
        if self.resolution < 0.01 or self.lookahead > 100:
            raise ConfigError(f"{prefix}resolution must be >= 0.01 m and lookahead <= 100 m")


@dataclass
class Nav2RecoveryConfig:
    """Nav2's default recoveries, in the order of its behaviour tree
    (navigate_to_pose_w_replanning_and_recovery): clear the local map, spin, wait, back up; one
    behaviour per failure, round robin, until ``retries`` have run."""

    spin_dist: float = 1.57
    """Spin: the turn in place, radians (Nav2's default)."""
    wait_duration: float = 5.0
    """Wait: seconds standing still (Nav2's default)."""
    backup_dist: float = 0.30
    """BackUp: metres driven straight back (Nav2's default); it stops short of a cell the global
    map shows occupied."""
    backup_speed: float = 0.05
    """BackUp's speed, m/s (Nav2's default)."""
    retries: int = 6
    """Recoveries per episode before it ends STUCK (Nav2's NavigateRecovery number_of_retries)."""

    def validate(self, prefix: str) -> None:
        for name in ("spin_dist", "wait_duration", "backup_dist", "backup_speed", "retries"):
            positive(self, name, prefix)
        if self.retries > 1000 or self.wait_duration > 1000:
            raise ConfigError(f"{prefix}retries and wait_duration must be at most 1000")


@dataclass
class VisualRecoveryConfig:
    """depthnav's recovery for a narrow-field depth camera: turn in steps through a full circle,
    looking at each heading (every look feeds the maps), score the free depth seen there, face
    the freest heading that the global map leaves open, plan the global path again; if the local
    planner still finds nothing, back up and try once more."""

    step: float = 0.8
    """Turn between two looks, radians (under the camera's 0.94 rad field of view, so the looks
    overlap)."""
    free_range: float = 3.0
    """Depths are scored up to this far, metres (farther counts as this far)."""
    path_weight: float = 0.5
    """Score bonus per unit of cos(heading - the global path's direction): ties go towards the path."""
    backup_dist: float = 0.30
    """The back-up after a scan that found nothing, metres (as Nav2's BackUp)."""
    backup_speed: float = 0.1
    """Its speed, m/s."""
    retries: int = 6
    """Recoveries per episode before it ends STUCK."""

    def validate(self, prefix: str) -> None:
        for name in ("step", "free_range", "backup_dist", "backup_speed", "retries"):
            positive(self, name, prefix)
        non_negative(self, "path_weight", prefix)
        if not 0.05 <= self.step <= 3.2:
            raise ConfigError(f"{prefix}step must be in [0.05, 3.2] rad; got {self.step}")
        if self.retries > 1000:
            raise ConfigError(f"{prefix}retries must be at most 1000")


@dataclass
class EgocylindricalConfig:
    """The egocentric cylindrical range image that perception-space checks use with
    ``planner.memory: egocylindrical`` (the ivaROS egocylindrical package's idea)."""

    width: int = 2048
    """Columns over the full circle (ivaROS's default): 3.1 mrad each, finer than the camera's
    5.8 to 7.2 mrad pixels, so every return of an image keeps a cell of its own and on one image
    the memory's check is the camera check (1024 columns already merge returns; the check's cost
    hardly depends on it, an image's insertion about linearly)."""
    height: int = 320
    """Rows over the vertical field of view (ivaROS's default): 6.25e-3 in slope each, just finer
    than the camera's rows (6.4e-3 to 7.2e-3)."""
    vertical_fov: float = 1.5708
    """Vertical field of view, radians, centred on the camera's height (ivaROS's default)."""
    max_age: float = 60.0
    """Points no image has shown (or confirmed) for longer than this are forgotten, simulated
    seconds (observe's ``t``; without it every image is at t = 0 and nothing ages)."""
    max_distance: float = 5.0
    """Points farther than this from the cylinder's axis (the camera's optical centre) are
    forgotten, metres."""
    clear_tolerance: float = 0.05
    """A stored point inside a new image's view is forgotten when the four pixels around it all
    show empty space more than this far beyond it, metres (it absorbs the pixels' and the cells'
    discretisation; raise it for a noisy sensor)."""

    def validate(self, prefix: str) -> None:
        for name in ("width", "height", "vertical_fov", "max_age", "max_distance", "clear_tolerance"):
            positive(self, name, prefix)
        if self.width > 8192 or self.height > 2048 or self.vertical_fov >= 3.14:
            raise ConfigError(f"{prefix}width must be at most 8192, height at most 2048 and vertical_fov "
                              "under pi rad")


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
    goal_approach: bool = True
    """Goal approach in every world: a goal (or carrot) more than ``route.rotate_threshold`` off
    the heading is faced first, the forest included, and a candidate that enters the goal
    tolerance before its first collision is free up to there, scored as reaching the goal and
    ends there. false: depthnav 0.x's behaviour (no rotation shim in the forest; candidates
    judged past the goal)."""
    global_map: Literal["walls", "seen"] = "walls"
    """What the global path is planned on: the walls only (the paper's: a building's floor plan),
    or the walls and every obstacle the robot's own depth images have marked (the cost map's
    marking rules, inflated by the checked radius), replanned every ``route.replan_period``."""
    recovery: Literal["none", "nav2", "visual"] = "none"
    """What runs when the local planner finds no candidate: nothing (the paper's), Nav2's default
    recoveries (``planner.nav2``) or depthnav's visual one (``planner.visual``)."""
    memory: Literal["none", "egocylindrical"] = "none"
    """What perception-space checks see: the newest depth image (the paper's PiPS), or an
    egocentric 360 deg range image of every image so far (``planner.egocylindrical``)."""
    score: ScoreConfig = field(default_factory=ScoreConfig)
    exhaustive: ExhaustiveConfig = field(default_factory=ExhaustiveConfig)
    dwa: DWAConfig = field(default_factory=DWAConfig)
    learned: LearnedConfig = field(default_factory=LearnedConfig)
    mppi: MPPIConfig = field(default_factory=MPPIConfig)
    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    route: RouteConfig = field(default_factory=RouteConfig)
    nav2: Nav2RecoveryConfig = field(default_factory=Nav2RecoveryConfig)
    visual: VisualRecoveryConfig = field(default_factory=VisualRecoveryConfig)
    egocylindrical: EgocylindricalConfig = field(default_factory=EgocylindricalConfig)

    def validate(self, prefix: str) -> None:
        for name in ("integration_dt", "cartesian_period", "check_period"):
            positive(self, name, prefix)
        if self.integration_dt < 1e-3:
            raise ConfigError(f"{prefix}integration_dt must be >= 0.001 s (finer ones only cost time)")
        if not 0 < self.perception_fraction <= 1:
            raise ConfigError(f"{prefix}perception_fraction must be in (0, 1]; got {self.perception_fraction}")
        for name in ("score", "exhaustive", "dwa", "learned", "mppi", "costmap", "route", "nav2", "visual",
                     "egocylindrical"):
            getattr(self, name).validate(f"{prefix}{name}.")
