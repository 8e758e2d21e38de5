"""The navigation stage's config: the world (barrel forest), the planners and the episode limits.

The robot, camera, trajectory family and labels are not here: they come from the model files
(the generation config each one carries), so the planners roll out exactly the trajectories and
see exactly the sensor the model was trained for.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

from depthnav.config.loader import Point, Range, check_range, non_negative, positive
from depthnav.config.noise import resolve_noise
from depthnav.config.planner import PlannerConfig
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
class NavigateConfig:
    """Everything `depthnav navigate` needs."""

    RENAMED: ClassVar[dict[str, str]] = {"recovery": "planner.recovery (none, nav2 or visual)",
                                         "recovery_turn": "planner.visual.step"}
    """Keys of earlier versions and what replaced them."""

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
    renderer: Literal["gl", "raycast", "analytic"] = "analytic"
    """Depth renderer, as for generate: the compiled closed-form ray caster (the default: raycast's
    images to 1e-5 m, no OpenGL), mj_multiRay ray casting, or MuJoCo's offscreen OpenGL."""
    threads: int = 1
    """Intra-op threads of model inference in each worker process (batch-1 planning gains nothing
    from more, and on a busy machine more multiply its latency); workers x threads beyond the
    cores is refused."""
    sensor_noise: str = "none"
    """What the robot's depth sensor adds to the rendered images: a noise preset (none, kinect,
    kinect_heavy) or a noise YAML file. Every planner sees, checks against and maps the noisy
    image, as a real robot would; image n of an episode is keyed by (seed, the episode's scene, n)."""
    record_states: bool = True
    """Record every replanning's state (world pose, v, w) and each episode's world in
    ``RUN/states.h5`` (48 bytes a replanning), the input of ``depthnav generate --from-run``."""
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
