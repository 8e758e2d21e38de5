"""The navigation stage's config: the world (barrel forest), the planners and the episode limits.

The robot, camera, trajectory family and labels are not here: they come from the model files
(the generation config each one carries), so the planners roll out exactly the trajectories and
see exactly the sensor the model was trained for.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from depthnav.config.loader import Point, Range, check_range, non_negative, positive
from depthnav.config.noise import resolve_noise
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
    wall_thickness: float = 0.1
    """Thickness of the walls around the world, metres (just outside world_x x world_y)."""
    wall_height: float = 1.0
    """Height of those walls, metres: touching one is a collision like a barrel."""

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the forest's floor, metres."""
        return (self.world_x[0], self.world_x[1], self.world_y[0], self.world_y[1])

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
        for name in ("min_spacing", "barrel_radius", "barrel_height", "max_attempts", "wall_thickness", "wall_height"):
            positive(self, name, prefix)
        gx, gy = self.goal
        if not (self.world_x[0] <= gx <= self.world_x[1] and self.world_y[0] <= gy <= self.world_y[1]):
            raise ConfigError(f"{prefix}goal ({gx}, {gy}) lies outside the world (x {list(self.world_x)}, "
                              f"y {list(self.world_y)}); move the goal or widen {prefix}world_x/world_y")


@dataclass
class SectorConfig:
    """The Sector Worlds (the paper's second experiment; its sizes and objects are unpublished,
    these are depthnav's): a grid of square sectors, each wall between two neighbours has one
    door, objects stand inside the sectors and never in a door's approach or at a sector's
    centre (where episodes start and end). Static: the layout depends on world_seed only."""

    sectors_x: int = 3
    """Sectors along x."""
    sectors_y: int = 3
    """Sectors along y."""
    sector_size: float = 4.0
    """Side of one sector, metres (a 12 x 12 m world by default)."""
    door_width: float = 1.2
    """Width of each door, metres."""
    wall_thickness: float = 0.1
    """Thickness of every wall, metres."""
    wall_height: float = 1.0
    """Height of every wall, metres (above the robot and the camera)."""
    centre_clearance: float = 0.75
    """No object within this distance of a sector's centre, metres."""
    door_clearance: float = 0.7
    """No object within this distance of a door's centre, metres."""
    object_spacing: float = 0.4
    """Smallest gap between two objects' footprints, metres (about the robot's width)."""
    sparse_objects: int = 3
    """Objects per sector in sector_sparse (world A)."""
    dense_objects: int = 6
    """Objects per sector in sector_dense (world B)."""
    sparse_kinds: list[str] = field(default_factory=lambda: ["box", "cylinder", "pole"])
    """Object kinds of sector_sparse."""
    dense_kinds: list[str] = field(default_factory=lambda: ["box", "cylinder", "pole", "table", "low", "can"])
    """Object kinds of sector_dense."""
    pairs: int = 35
    """Start/goal sector pairs per world (the paper's 35)."""
    world_seed: int = 0
    """Seed of the static layout (walls' doors and objects)."""

    def validate(self, prefix: str) -> None:
        for name in ("sectors_x", "sectors_y", "sector_size", "door_width", "wall_thickness", "wall_height",
                     "centre_clearance", "door_clearance", "pairs"):
            positive(self, name, prefix)
        for name in ("object_spacing", "sparse_objects", "dense_objects", "world_seed"):
            non_negative(self, name, prefix)
        if self.sectors_x * self.sectors_y < 2:
            raise ConfigError(f"{prefix}sectors_x x sectors_y must be at least 2 (a start and a goal sector)")
        if self.sectors_x * self.sectors_y > 400 or self.pairs > 10_000 or self.sector_size > 100:
            raise ConfigError(f"{prefix}at most 400 sectors of at most 100 m and 10000 pairs")
        if self.door_width >= self.sector_size - 2 * self.wall_thickness:
            raise ConfigError(f"{prefix}door_width ({self.door_width} m) must be narrower than a sector's wall "
                              f"({self.sector_size} m)")
        if self.sparse_objects > 50 or self.dense_objects > 50:
            raise ConfigError(f"{prefix}sparse_objects and dense_objects must be at most 50 per sector")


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
    fallback: Literal["none", "widen", "exhaustive"] = "none"
    """When every learned candidate is rejected: none (the paper's table), widen (the next k most
    confident angles, then the next, then the exhaustive family) or exhaustive (that family at
    once); the extra checks are counted."""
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
    costmap_obstacle_range: float = 5.0
    """Points farther than this (z-depth from the camera) are not marked in the cost map, metres
    (Nav2's obstacle_max_range; 5 m: the whole sensor range, as the paper's setup)."""
    costmap_min_height: float = 0.0
    """Points are marked from max(robot.floor_tolerance, this) above the floor, metres: raise it
    (Nav2 configurations use 0.05-0.1 m) so a noisy sensor's floor is not mapped as obstacles."""
    mppi_samples: int = 1000
    """Control sequences MPPI samples per replanning (its check count; Nav2's default batch)."""
    mppi_horizon: float = 2.8
    """How far ahead MPPI rolls its sequences out, seconds (Nav2: 56 steps of 0.05 s)."""
    mppi_noise_v: float = 0.2
    """Std of MPPI's linear-speed perturbations, m/s."""
    mppi_noise_w: float = 0.4
    """Std of MPPI's turn-rate perturbations, rad/s."""
    mppi_temperature: float = 0.03
    """Softmax temperature of MPPI's averaging. The costs are normalised to [0, 1] first, so
    Nav2's 0.3 (on its unnormalised critics) weighs the samples almost evenly here: the robot
    then crept at about 0.2 m/s (33 s against 15 s for 8 m); 0.03 drives at the others' speed."""
    lookahead: float = 2.0
    """Distance along the global path from the robot's nearest path point to its carrot (the
    local planners' goal), metres; the barrel forest's path is the straight line to the goal and
    its carrot the goal itself."""
    global_resolution: float = 0.05
    """Cell side of the global planner's occupancy grid, metres."""
    rotate_threshold: float = 1.0
    """Following a global path, the robot first turns in place to face a carrot more than this
    far off its heading, radians (as Nav2's rotation shim does); 0 turns it off. Never in the
    barrel forest, whose target is the goal ahead."""
    path_clearance: float = 0.2
    """The global path keeps this much more than the robot's checked radius from the walls,
    metres (SPL's shortest path does not: it is the tightest a robot of that size can drive)."""

    def validate(self, prefix: str) -> None:
        for name in ("exhaustive_angles", "dwa_speeds", "dwa_turn_rates", "dwa_window", "dwa_horizon", "k", "sigma",
                     "integration_dt", "cartesian_period", "check_period", "costmap_resolution", "mppi_samples",
                     "mppi_horizon", "mppi_noise_v", "mppi_noise_w", "mppi_temperature", "lookahead",
                     "global_resolution"):
            positive(self, name, prefix)
        for name in ("min_free_distance", "goal_heading", "path_heading", "path_distance", "goal_distance", "obstacle",
                     "path_clearance", "rotate_threshold", "costmap_min_height"):
            non_negative(self, name, prefix)
        positive(self, "costmap_obstacle_range", prefix)
        if (self.exhaustive_angles > 10_000 or self.dwa_speeds * self.dwa_turn_rates > 10_000
                or self.mppi_samples > 10_000):
            raise ConfigError(f"{prefix}exhaustive_angles, dwa_speeds x dwa_turn_rates and mppi_samples must be at "
                              "most 10000 candidates per replanning")
        if self.mppi_horizon > 30 or self.global_resolution < 0.01 or self.lookahead > 100:
            raise ConfigError(f"{prefix}mppi_horizon must be <= 30 s, global_resolution >= 0.01 m and lookahead "
                              "<= 100 m")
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
    threads: int = 1
    """Intra-op threads of model inference in each worker process (batch-1 planning gains nothing
    from more, and on a busy machine more multiply its latency); workers x threads beyond the
    cores is refused."""
    sensor_noise: str = "none"
    """What the robot's depth sensor adds to the rendered images: a noise preset (none, kinect,
    kinect_heavy) or a noise YAML file. Every planner sees, checks against and maps the noisy
    image, as a real robot would; image n of an episode is keyed by (seed, the episode's scene, n)."""
    knowledge: list[str] = field(default_factory=lambda: ["perception", "costmap"])
    """What the checked planners know, each run separately: perception (PiPS on the current
    image) and/or costmap (every obstacle point seen)."""
    world: str = "forest"
    """forest (the barrel forest), sector_sparse, sector_dense, or a YAML world file."""
    forest: ForestConfig = field(default_factory=ForestConfig)
    sector: SectorConfig = field(default_factory=SectorConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)

    def validate(self) -> None:
        positive(self, "scenes", "")
        positive(self, "threads", "")
        resolve_noise(self.sensor_noise, "sensor_noise")
        if self.threads > 256:
            raise ConfigError(f"threads must be at most 256; got {self.threads}")
        non_negative(self, "seed", "")
        if self.recovery:
            positive(self, "recovery_turn", "")
        if self.scenes > 1_000_000:
            raise ConfigError(f"scenes ({self.scenes}) must be at most 1,000,000 per barrel count")
        for name in ("goal_tolerance", "timeout", "stuck_time", "stuck_distance"):
            positive(self, name, "")
        if self.timeout > 100_000 or self.stuck_time > self.timeout:
            raise ConfigError(f"timeout ({self.timeout} s) must be at most 100000 s and stuck_time "
                              f"({self.stuck_time} s) at most the timeout")
        if not self.barrels or any(b < 0 for b in self.barrels):
            raise ConfigError(f"barrels must be a non-empty list of counts >= 0; got {self.barrels}")
        if not self.knowledge or any(k not in ("perception", "costmap") for k in self.knowledge) \
                or len(set(self.knowledge)) != len(self.knowledge):
            raise ConfigError(f"knowledge must list perception and/or costmap, each once; got {self.knowledge}")
        if not self.world:
            raise ConfigError("world must be forest, sector_sparse, sector_dense or a YAML world file")
        self.forest.validate("forest.")
        self.sector.validate("sector.")
        gx, gy = self.forest.goal
        if (gx * gx + gy * gy) ** 0.5 <= self.goal_tolerance:
            raise ConfigError(f"the goal ({gx}, {gy}) is within goal_tolerance ({self.goal_tolerance} m) of the "
                              "start: every episode would succeed at once; move forest.goal or lower goal_tolerance")
        self.planner.validate("planner.")
