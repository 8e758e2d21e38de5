"""Configuration: typed dataclasses loaded from YAML and overridden from the command line.

Every number the pipeline uses lives here with its unit, so nothing is a literal in code. Loading
is strict: an unknown key, a value of the wrong type or an invalid value raises
:class:`~depthnav.errors.ConfigError` naming the dotted key (``scene.x_range``).

Defaults are the paper's and the reference facts (TurtleBot 2, simulated Kinect decimated to
140x120, three trash cans 1-5 m ahead); ``configs/generate.yaml`` spells them out.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

import yaml

from depthnav.errors import ConfigError

Range = tuple[float, float]


@dataclass
class RobotConfig:
    """The robot's solid model and limits (TurtleBot 2 / Kobuki)."""

    radius: float = 0.178
    """Radius of the robot's cylinder, metres."""
    height: float = 0.48
    """Height of the robot's cylinder above the floor, metres."""
    safety_expansion: float = 0.02
    """Added to the radius for collision checks, metres."""
    floor_tolerance: float = 0.03
    """The checked solid starts this far above the floor so the floor never collides, metres."""
    max_speed: float = 0.7
    """Linear speed limit, m/s."""
    max_turn_rate: float = math.pi
    """Angular speed limit, rad/s (180 deg/s)."""
    max_accel: float = 0.55
    """Linear acceleration limit, m/s^2."""
    max_turn_accel: float = 1.78
    """Angular acceleration limit, rad/s^2."""

    def validate(self, prefix: str) -> None:
        for name in ("radius", "height", "max_speed", "max_turn_rate", "max_accel", "max_turn_accel"):
            _positive(self, name, prefix)
        for name in ("safety_expansion", "floor_tolerance"):
            _non_negative(self, name, prefix)
        if self.floor_tolerance >= self.height:
            raise ConfigError(f"{prefix}floor_tolerance ({self.floor_tolerance}) must be below "
                              f"{prefix}height ({self.height})")


@dataclass
class CameraConfig:
    """The depth sensor: pinhole intrinsics of the decimated image, mount and range.

    Pixel (row v, column u) looks along the ray (1, -(u - cx) / fx, -(v - cy) / fy) in the robot
    frame (x forward, y left, z up) from the optical centre; depth is z-depth (distance along the
    optical axis), as a Kinect reports it.
    """

    width: int = 140
    """Image width, pixels."""
    height: int = 120
    """Image height, pixels."""
    fx: float = 138.565
    """Horizontal focal length, pixels (554.26 / 4)."""
    fy: float = 138.565
    """Vertical focal length, pixels (554.26 / 4)."""
    cx: float = 69.5
    """Principal point column, pixels, 0-indexed pixel centres ((width - 1) / 2)."""
    cy: float = 59.5
    """Principal point row, pixels, 0-indexed pixel centres ((height - 1) / 2)."""
    mount_x: float = -0.087
    """Optical centre ahead of the base centre, metres (negative: behind)."""
    mount_z: float = 0.297
    """Optical centre above the floor, metres."""
    min_range: float = 0.4
    """Nearer returns are NaN, metres."""
    max_range: float = 5.0
    """Farther returns (and no return) are NaN, metres."""

    def validate(self, prefix: str) -> None:
        for name in ("width", "height", "fx", "fy", "mount_z", "min_range"):
            _positive(self, name, prefix)
        if self.max_range <= self.min_range:
            raise ConfigError(f"{prefix}max_range ({self.max_range}) must exceed "
                              f"{prefix}min_range ({self.min_range})")


@dataclass
class SceneConfig:
    """How each sample's obstacles (trash cans) are drawn, in the robot's start frame."""

    n_cans: int = 3
    """Number of cans per scene."""
    can_radius: Range = (0.229, 0.229)
    """Uniform range of can radii, metres (equal ends: a fixed size)."""
    can_height: Range = (0.737, 0.737)
    """Uniform range of can heights, metres."""
    x_range: Range = (1.0, 5.0)
    """Uniform range of can centres ahead of the robot, metres."""
    y_range: Range = (-3.0, 3.0)
    """Uniform range of can centres to the robot's left, metres."""
    min_spacing: float = 0.0
    """Smallest gap between two cans' surfaces, metres (0: they may touch, never overlap)."""
    robot_clearance: float = 0.1
    """Smallest gap between a can and the robot's safety-expanded starting footprint, metres."""
    max_attempts: int = 10000
    """Rejection-sampling draws per scene before it is declared infeasible."""

    def validate(self, prefix: str) -> None:
        _non_negative(self, "n_cans", prefix)
        _positive(self, "max_attempts", prefix)
        _non_negative(self, "min_spacing", prefix)
        _non_negative(self, "robot_clearance", prefix)
        for name in ("can_radius", "can_height"):
            _range(self, name, prefix, positive=True)
        for name in ("x_range", "y_range"):
            _range(self, name, prefix, positive=False)


@dataclass
class TrajectoryConfig:
    """The departure-angle trajectory family (near-identity controller on a unicycle)."""

    n_angles: int = 51
    """Departure angles, evenly spaced over [-max_angle, max_angle], ends included."""
    max_angle: float = 0.4
    """Largest departure angle, radians."""
    speed: float = 0.5
    """Speed of the desired point along the departure line, m/s."""
    initial_speed: float = 0.0
    """Robot's linear speed at t = 0, m/s (0: from rest)."""
    horizon: float = 10.0
    """Trajectory duration, seconds."""
    pose_dt: float = 0.1
    """Time between stored poses, seconds (horizon / pose_dt + 1 poses)."""
    integration_dt: float = 0.01
    """Fixed RK4 step, seconds; must divide pose_dt (0.01 s: within 0.01 mm of DOP853 at 1e-11)."""
    c_p: float = 1.0
    """Position gain of the nose-point controller, 1/s^2."""
    c_d: float = 5.0
    """Velocity gain of the nose-point controller, 1/s."""
    c_lambda: float = 1.0
    """Decay rate of the nose offset lambda, 1/s."""
    epsilon: float = 0.01
    """Asymptotic nose offset, metres."""
    lambda0: float = 0.15
    """Initial nose offset, metres."""

    def validate(self, prefix: str) -> None:
        for name in ("n_angles", "speed", "horizon", "pose_dt", "integration_dt", "c_p", "c_d",
                     "c_lambda", "epsilon", "lambda0"):
            _positive(self, name, prefix)
        _non_negative(self, "max_angle", prefix)
        _non_negative(self, "initial_speed", prefix)
        steps = self.pose_dt / self.integration_dt
        if abs(steps - round(steps)) > 1e-9:
            raise ConfigError(f"{prefix}integration_dt ({self.integration_dt}) must divide "
                              f"{prefix}pose_dt ({self.pose_dt})")
        poses = self.horizon / self.pose_dt
        if abs(poses - round(poses)) > 1e-9:
            raise ConfigError(f"{prefix}pose_dt ({self.pose_dt}) must divide "
                              f"{prefix}horizon ({self.horizon})")


@dataclass
class LabelConfig:
    """How collision checks become labels."""

    collision_free_threshold: float = 4.0
    """An angle is collision-free when its last free pose is at least this far away, metres."""
    min_check_x: float = 0.05
    """Perception checks skip poses with x at or below this, metres (the paper's rule)."""

    def validate(self, prefix: str) -> None:
        _positive(self, "collision_free_threshold", prefix)


@dataclass
class GenerateConfig:
    """Everything `depthnav generate` needs; the data-affecting part is stored in every file."""

    samples: int = 10000
    """Number of samples (scenes) in the dataset."""
    seed: int = 0
    """Run seed; each sample's generator is spawned from (seed, split, index)."""
    split: Literal["train", "test"] = "train"
    """Which split: the same seed gives disjoint scenes for train and test."""
    renderer: Literal["gl", "raycast"] = "gl"
    """Depth renderer: MuJoCo's offscreen OpenGL renderer, or mj_multiRay ray casting (no OpenGL)."""
    block_size: int = 50
    """Samples per work unit; also the unit of resumption. Part of the data's identity."""
    compression_level: int = 3
    """gzip level (0-9) of the depth images. Measured on these images: level 3 compresses in half
    the time of level 4 for files about 30% larger (roughly 2 kB per image)."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    labels: LabelConfig = field(default_factory=LabelConfig)

    def validate(self) -> None:
        _positive(self, "samples", "")
        _non_negative(self, "seed", "")
        _positive(self, "block_size", "")
        if not 0 <= self.compression_level <= 9:
            raise ConfigError(f"compression_level ({self.compression_level}) must be in 0..9")
        self.robot.validate("robot.")
        self.camera.validate("camera.")
        self.scene.validate("scene.")
        self.trajectory.validate("trajectory.")
        self.labels.validate("labels.")


T = TypeVar("T")


def from_dict(cls: type[T], data: dict[str, Any], prefix: str = "") -> T:
    """Build dataclass ``cls`` from a nested dict, converting each value by the field's type.

    Raises ConfigError naming the dotted key for unknown keys and unconvertible values.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'} must be a mapping, got {data!r}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            raise ConfigError(f"unknown config key '{prefix}{key}' (known keys here: "
                              f"{', '.join(sorted(fields))})")
        kwargs[key] = _convert(hints[key], value, f"{prefix}{key}")
    return cls(**kwargs)


def to_dict(cfg: Any) -> dict[str, Any]:
    """The config as plain nested dicts and lists, ready for YAML or JSON."""
    out = dataclasses.asdict(cfg)
    return _listify(out)


def _listify(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _listify(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_listify(v) for v in value]
    return value


def dump_yaml(cfg: Any) -> str:
    """The config as YAML text (the form stored in every artifact)."""
    return yaml.safe_dump(to_dict(cfg), sort_keys=False, default_flow_style=None)


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``"scene.n_cans=5"`` into (["scene", "n_cans"], 5), the value parsed as YAML."""
    if "=" not in text:
        raise ConfigError(f"override '{text}' must look like key.sub=value (e.g. scene.n_cans=5)")
    key, raw = text.split("=", 1)
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return key.strip().split("."), value


def merge_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``key.sub=value`` overrides to a nested dict (in place) and return it."""
    for text in overrides:
        path, value = parse_override(text)
        node = data
        for part in path[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ConfigError(f"override '{text}': '{part}' is not a section")
            node = child
        node[path[-1]] = value
    return data


def load_config(cls: type[T], path: Path | None, overrides: list[str] | None = None) -> T:
    """Load ``cls`` from a YAML file (or its defaults when ``path`` is None), apply overrides,
    validate, and return it."""
    data: dict[str, Any] = {}
    if path is not None:
        if not path.is_file():
            raise ConfigError(f"config file {path} does not exist; pass one from configs/ "
                              "(e.g. configs/generate.yaml)")
        try:
            loaded = yaml.safe_load(path.read_text())
        except yaml.YAMLError as exc:
            first = str(exc).splitlines()[0]
            raise ConfigError(f"config file {path} is not valid YAML ({first})") from None
        data = loaded or {}
        if not isinstance(data, dict):
            raise ConfigError(f"config file {path} must hold a mapping of keys to values")
    merge_overrides(data, overrides or [])
    cfg = from_dict(cls, data)
    validate = getattr(cfg, "validate", None)
    if validate is not None:
        validate()
    return cfg


def _convert(tp: Any, value: Any, key: str) -> Any:
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value if value is not None else {}, f"{key}.")
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            raise ConfigError(f"{key} must be one of {', '.join(map(str, choices))}; got {value!r}")
        return value
    if origin is list:
        if isinstance(value, str):
            value = [v for v in value.split(",") if v.strip()]  # "3,5,7" from the command line
        if isinstance(value, (int, float)):
            value = [value]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key} must be a list like [3, 5, 7]; got {value!r}")
        return [_convert(get_args(tp)[0], v, key) for v in value]
    if origin is tuple:
        args = get_args(tp)
        if isinstance(value, (int, float, str)) and len(args) == 2:
            value = [value, value]  # a scalar range means a fixed value
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise ConfigError(f"{key} must be a list of {len(args)} values like [low, high]; "
                              f"got {value!r}")
        return tuple(_convert(a, v, key) for a, v in zip(args, value))
    if origin in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(args[0], value, key)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{key} must be true or false; got {value!r}")
    if tp is int:
        if isinstance(value, bool):
            raise ConfigError(f"{key} must be an integer; got {value!r}")
        try:
            as_float = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{key} must be an integer; got {value!r}") from None
        if not as_float.is_integer():
            raise ConfigError(f"{key} must be an integer; got {value!r}")
        return int(as_float)
    if tp is float:
        if isinstance(value, bool):
            raise ConfigError(f"{key} must be a number; got {value!r}")
        try:
            result = float(value)  # YAML reads 1e-3 as a string
        except (TypeError, ValueError):
            raise ConfigError(f"{key} must be a number; got {value!r}") from None
        if not math.isfinite(result):
            raise ConfigError(f"{key} must be finite; got {value!r}")
        return result
    if tp is str:
        return str(value)
    return value


def _positive(cfg: Any, name: str, prefix: str) -> None:
    value = getattr(cfg, name)
    if not value > 0:
        raise ConfigError(f"{prefix}{name} must be positive; got {value}")


def _non_negative(cfg: Any, name: str, prefix: str) -> None:
    value = getattr(cfg, name)
    if value < 0:
        raise ConfigError(f"{prefix}{name} must not be negative; got {value}")


def _range(cfg: Any, name: str, prefix: str, positive: bool) -> None:
    low, high = getattr(cfg, name)
    if low > high:
        raise ConfigError(f"{prefix}{name} [{low}, {high}] is empty; give [low, high] with low <= high")
    if positive and low <= 0:
        raise ConfigError(f"{prefix}{name} [{low}, {high}] must be positive")


@dataclass
class PreprocessConfig:
    """How raw metric depth becomes network input (baked into exported models)."""

    fill: float = 5.0
    """Depth given to NaN pixels before normalisation, metres (no return: as far as the range)."""
    min_std: float = 0.01
    """Floor on the per-pixel std used for normalisation, metres (pixels that never vary)."""
    input_size: int = 227
    """Side of the square AlexNet input, pixels (the compact network keeps 140x120)."""

    def validate(self, prefix: str) -> None:
        _positive(self, "min_std", prefix)
        _positive(self, "input_size", prefix)


@dataclass
class TrainConfig:
    """Everything `depthnav train` needs; stored in every checkpoint."""

    head: Literal["regression", "best_angle", "collision_free"] = "collision_free"
    """Output mapping: departure-angle regression, best-angle classes, or 51 binary classifiers."""
    arch: Literal["alexnet", "compact"] = "alexnet"
    """The paper's ImageNet AlexNet, or a small network trained from scratch at 140x120."""
    labels: Literal["perception", "world"] = "perception"
    """Which checker's distances become targets (the paper's: perception)."""
    weights: str = "imagenet"
    """AlexNet initial weights: imagenet (torch hub cache), none (random), or a state-dict path."""
    epochs: int = 35
    """Training epochs (the paper's loss levelled off after about 35)."""
    batch_size: int = 600
    """Training batch size (the paper's)."""
    eval_batch_size: int = 256
    """Batch size for evaluation and feature caching."""
    lr: float = 1e-3
    """Adam learning rate."""
    weight_decay: float = 0.0
    """Adam weight decay."""
    neck_width: int = 1024
    """Width of the layer before the head (the paper's '1024xK' last layer)."""
    dropout: float = 0.5
    """Dropout before the neck and the head (as in AlexNet's classifier)."""
    freeze_backbone: bool = False
    """Train only the neck and head on cached backbone features (fast on CPU)."""
    tie_tolerance: float = 0.05
    """Distances within this of the greatest count as tied for the best angle, metres."""
    seed: int = 0
    """Seed of initialisation, shuffling and dropout."""
    num_workers: int = 0
    """DataLoader worker processes (each opens the HDF5 file itself)."""
    device: Literal["auto", "cpu", "cuda"] = "auto"
    """auto: CUDA with mixed precision when present, else CPU."""
    log_images: int = 4
    """Validation images drawn to TensorBoard each epoch."""
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)

    def validate(self) -> None:
        for name in ("epochs", "batch_size", "eval_batch_size", "lr", "neck_width"):
            _positive(self, name, "")
        for name in ("weight_decay", "tie_tolerance", "seed", "num_workers", "log_images"):
            _non_negative(self, name, "")
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"dropout must be in [0, 1); got {self.dropout}")
        if self.freeze_backbone and self.arch != "alexnet":
            raise ConfigError("freeze_backbone needs arch alexnet (the compact network has no "
                              "pretrained backbone); drop --freeze-backbone or use --arch alexnet")
        self.preprocess.validate("preprocess.")


@dataclass
class ForestConfig:
    """The barrel-forest world, in the robot's start frame (start at the origin, heading +x)."""

    world_x: Range = (-1.0, 9.0)
    """World extent along x, metres (10 m)."""
    world_y: Range = (-3.0, 3.0)
    """World extent along y, metres (6 m)."""
    goal: Range = (8.0, 0.0)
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
            _range(self, name, prefix, positive=False)
        for name in ("min_spacing", "barrel_radius", "barrel_height", "max_attempts"):
            _positive(self, name, prefix)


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
            _positive(self, name, prefix)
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
    robot: RobotConfig = field(default_factory=RobotConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    labels: LabelConfig = field(default_factory=LabelConfig)
    forest: ForestConfig = field(default_factory=ForestConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)

    def validate(self) -> None:
        _positive(self, "scenes", "")
        for name in ("goal_tolerance", "timeout", "stuck_time", "stuck_distance"):
            _positive(self, name, "")
        if not self.barrels or any(b < 0 for b in self.barrels):
            raise ConfigError(f"barrels must be a non-empty list of counts >= 0; got {self.barrels}")
        self.robot.validate("robot.")
        self.camera.validate("camera.")
        self.trajectory.validate("trajectory.")
        self.forest.validate("forest.")
        self.planner.validate("planner.")
