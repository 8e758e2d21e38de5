"""The generation stage's config: robot, camera, scene, trajectory family and labels.

Defaults are the paper's and the reference facts (TurtleBot 2, simulated Kinect decimated to
140x120, three trash cans 1-5 m ahead); ``configs/generate.yaml`` spells them out. The robot,
camera, trajectory and label sections (:data:`EMBODIMENT_SECTIONS`) travel with every dataset,
checkpoint and exported model: they are the embodiment a model was trained for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

from depthnav.config.backdrop import WallsConfig, check_backdrop
from depthnav.config.loader import Range, check_range, non_negative, positive, to_dict
from depthnav.errors import ConfigError

MAX_POSES = 100_000
"""Poses per trajectory (and RK4 steps per pose) beyond this are refused: memory, not physics."""
MAX_ANGLES = 10_000
MAX_RANGE = 20.0
"""The far clip plane of the rendered scenes, metres."""
MAX_SAMPLES = 100_000_000
"""More samples than this would take weeks on one machine; such a run is refused."""

OBJECT_KINDS = ("can", "cylinder", "pole", "box", "table", "low", "wall")
"""The object kinds of the obstacle library (:mod:`depthnav.objects` builds and samples each):
the names ``scene.kinds`` and world files may use."""

EMBODIMENT_SECTIONS = ("robot", "camera", "trajectory", "labels")
"""The generation config's sections a trained model depends on (the scene does not: a model
trained on three cans is used among any number of barrels)."""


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
            positive(self, name, prefix)
        for name in ("safety_expansion", "floor_tolerance"):
            non_negative(self, name, prefix)
        if self.floor_tolerance >= self.height:
            raise ConfigError(f"{prefix}floor_tolerance ({self.floor_tolerance}) must be below "
                              f"{prefix}height ({self.height})")


MIN_IMAGE_SIDE = 16
"""Smallest image width or height, pixels."""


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
    pitch: float = 0.0
    """Tilt of the optical axis about the robot's y axis, radians, positive down (ROS's sense:
    0.1745 looks 10 degrees below the horizon)."""
    roll: float = 0.0
    """Rotation about the optical axis, radians, positive when the image's left side rises
    (a right-hand turn about the forward axis)."""

    TILT_KEYS: ClassVar[tuple[str, ...]] = ("pitch", "roll")
    """The keys added with tilted mounts; a level camera's stored config leaves them out, so the
    files of level cameras stay exactly as they were (the keys load back as 0)."""
    MAX_PITCH: ClassVar[float] = 1.0
    """Largest |pitch|, radians (57 degrees): beyond it the camera sees the floor or the sky only."""
    MAX_ROLL: ClassVar[float] = 0.8
    """Largest |roll|, radians (46 degrees)."""
    MAX_FOV: ClassVar[float] = 170.0
    """Widest field of view on either axis, degrees: a pinhole camera nearer 180 maps the whole
    view into a few pixels at its centre (a fisheye lens is calibrated as equidistant instead)."""

    @property
    def level(self) -> bool:
        """Whether the optical axis is horizontal and the image upright (pitch = roll = 0)."""
        return self.pitch == 0.0 and self.roll == 0.0

    def validate(self, prefix: str) -> None:
        for name, most, example in (("pitch", self.MAX_PITCH, "10 deg down is pitch: 0.1745"),
                                    ("roll", self.MAX_ROLL, "5 deg with the image's left side up is roll: 0.0873")):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and abs(value) <= most):
                raise ConfigError(f"{prefix}{name} ({value}) must be radians within +-{most} "
                                  f"({math.degrees(most):.0f} deg); {example}")
        for name in ("width", "height", "fx", "fy", "mount_z", "min_range"):
            positive(self, name, prefix)
        if self.max_range > MAX_RANGE:
            raise ConfigError(f"{prefix}max_range ({self.max_range}) must be at most {MAX_RANGE} m (the "
                              "renderers' far plane); a Kinect-class sensor reads about 5 m")
        if self.width > 4096 or self.height > 4096:
            raise ConfigError(f"{prefix}width and height must be at most 4096 pixels")
        if self.width < MIN_IMAGE_SIDE or self.height < MIN_IMAGE_SIDE:
            raise ConfigError(f"{prefix}width and height must be at least {MIN_IMAGE_SIDE} pixels (got "
                              f"{self.width}x{self.height}): smaller images hold too little to learn from")
        if self.max_range <= self.min_range:
            raise ConfigError(f"{prefix}max_range ({self.max_range}) must exceed "
                              f"{prefix}min_range ({self.min_range})")
        if not (0.0 <= self.cx <= self.width - 1 and 0.0 <= self.cy <= self.height - 1):
            raise ConfigError(f"{prefix}cx, cy ({self.cx}, {self.cy}) must lie inside the image (0..{self.width - 1}, "
                              f"0..{self.height - 1}); the centred value is ((width-1)/2, (height-1)/2)")
        if self.fx > 100 * self.width or self.fy > 100 * self.height:
            raise ConfigError(f"{prefix}fx, fy ({self.fx}, {self.fy}) are over 100 times the image size: a field "
                              "of view under 0.6 degrees sees nothing to plan with")
        fovs = {axis: math.degrees(math.atan((c + 0.5) / f) + math.atan((n - 0.5 - c) / f))
                for axis, c, f, n in (("horizontal", self.cx, self.fx, self.width),
                                      ("vertical", self.cy, self.fy, self.height))}
        wide = [f"{axis} {fov:.1f}" for axis, fov in fovs.items() if fov > self.MAX_FOV]
        if wide:
            raise ConfigError(f"{prefix}fx, fy ({self.fx:g}, {self.fy:g}) give a field of view of {' and '.join(wide)} "
                              f"deg, wider than the {self.MAX_FOV:g} deg depthnav takes for a pinhole camera; check "
                              "the calibration (a fisheye lens is calibrated as equidistant and rectified first)")


@dataclass
class SceneConfig:
    """How each sample's obstacles are drawn, in the robot's start frame.

    Family ``cans`` (the paper's, the default): ``n_cans`` upright trash cans. Family ``mixed``:
    ``min_objects`` to ``max_objects`` objects of the library in :mod:`depthnav.objects` (kinds
    from ``kinds``, sizes from its sampler). Both share the region, spacing, clearance and
    attempt keys.
    """

    n_cans: int = 3
    """Number of cans per scene."""
    can_radius: Range = (0.229, 0.229)
    """Uniform range of can radii, metres (equal ends: a fixed size)."""
    can_height: Range = (0.737, 0.737)
    """Uniform range of can heights, metres."""
    x_range: Range = (1.0, 5.0)
    """Uniform range of can (or object) centres ahead of the robot, metres."""
    y_range: Range = (-3.0, 3.0)
    """Uniform range of can (or object) centres to the robot's left, metres."""
    min_spacing: float = 0.0
    """Smallest gap between two cans' surfaces (or two objects' footprints), metres (0: they may
    touch, never overlap)."""
    robot_clearance: float = 0.1
    """Smallest gap between a can (or an object's footprint) and the robot's safety-expanded
    starting footprint, metres."""
    max_attempts: int = 10000
    """Rejection-sampling draws per scene before it is declared infeasible."""
    family: Literal["cans", "mixed"] = "cans"
    """Which scenes: ``cans`` (n_cans trash cans) or ``mixed`` (objects of ``kinds``)."""
    kinds: list[str] = field(default_factory=lambda: ["can", "cylinder", "pole", "box", "table", "low"])
    """Object kinds a mixed scene draws from, each object's kind uniform over this list."""
    min_objects: int = 1
    """Fewest objects in a mixed scene (the count is uniform in [min_objects, max_objects])."""
    max_objects: int = 5
    """Most objects in a mixed scene."""
    backdrop: Literal["none", "walls"] = "none"
    """What stands behind and beside the objects: ``none`` (open floor, the paper's) or ``walls``
    (room walls placed as ``walls`` says, from a random stream of their own: the objects are the
    same as without them)."""
    walls: WallsConfig = field(default_factory=WallsConfig)
    """Where the backdrop walls may stand (``backdrop: walls`` only)."""

    MIXED_KEYS: ClassVar[tuple[str, ...]] = ("family", "kinds", "min_objects", "max_objects")
    """The keys added with the mixed family; a cans dataset's stored config leaves them out, so
    cans files stay exactly as they were (the keys load back as their defaults)."""
    BACKDROP_KEYS: ClassVar[tuple[str, ...]] = ("backdrop", "walls")
    """The keys added with the backdrop; a dataset without walls leaves them out of its stored
    config, so its file is exactly what it was before they existed."""
    MAX_OBJECTS: ClassVar[int] = 50
    """Largest max_objects: the rendered model holds SOLIDS_PER_OBJECT slots per object."""
    SOLIDS_PER_OBJECT: ClassVar[int] = 5
    """Most solids one object of the library has (a table: four legs and its top)."""

    @property
    def has_backdrop(self) -> bool:
        """Whether the scenes stand among backdrop walls (``backdrop`` is not ``none``)."""
        return self.backdrop != "none"

    @property
    def solid_slots(self) -> int:
        """Solid rows a mixed scene is stored and rendered with: max_objects * SOLIDS_PER_OBJECT."""
        return self.max_objects * self.SOLIDS_PER_OBJECT

    def validate(self, prefix: str) -> None:
        non_negative(self, "n_cans", prefix)
        positive(self, "max_attempts", prefix)
        non_negative(self, "min_spacing", prefix)
        non_negative(self, "robot_clearance", prefix)
        for name in ("can_radius", "can_height"):
            check_range(self, name, prefix, positive=True)
        for name in ("x_range", "y_range"):
            check_range(self, name, prefix, positive=False)
        valid = ", ".join(OBJECT_KINDS)
        unknown = [kind for kind in self.kinds if kind not in OBJECT_KINDS]
        if unknown:
            raise ConfigError(f"{prefix}kinds has unknown kind(s) {', '.join(map(repr, unknown))}; "
                              f"use any of {valid}")
        if not self.kinds:
            raise ConfigError(f"{prefix}kinds is empty; name at least one of {valid}")
        non_negative(self, "min_objects", prefix)
        positive(self, "max_objects", prefix)
        if self.min_objects > self.max_objects:
            raise ConfigError(f"{prefix}min_objects ({self.min_objects}) must be at most {prefix}max_objects "
                              f"({self.max_objects}); lower min_objects or raise max_objects")
        if self.max_objects > self.MAX_OBJECTS:
            raise ConfigError(f"{prefix}max_objects ({self.max_objects}) must be at most {self.MAX_OBJECTS}")
        self.walls.validate(f"{prefix}walls.")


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
            positive(self, name, prefix)
        if not 0 < self.max_angle <= math.pi / 2:
            raise ConfigError(f"{prefix}max_angle must be in (0, pi/2] radians (the paper's 0.4); got {self.max_angle}")
        non_negative(self, "initial_speed", prefix)
        if self.n_angles > MAX_ANGLES:
            raise ConfigError(f"{prefix}n_angles must be at most {MAX_ANGLES}; got {self.n_angles}")
        if self.n_angles < 2:
            raise ConfigError(f"{prefix}n_angles must be at least 2 (a grid over [-max_angle, max_angle]); "
                              f"got {self.n_angles}")
        steps = self.pose_dt / self.integration_dt
        if abs(steps - round(steps)) > 1e-9:
            raise ConfigError(f"{prefix}integration_dt ({self.integration_dt}) must divide "
                              f"{prefix}pose_dt ({self.pose_dt})")
        poses = self.horizon / self.pose_dt
        if abs(poses - round(poses)) > 1e-9:
            raise ConfigError(f"{prefix}pose_dt ({self.pose_dt}) must divide "
                              f"{prefix}horizon ({self.horizon})")
        if poses > MAX_POSES or steps > MAX_POSES:
            raise ConfigError(f"{prefix}horizon / pose_dt ({poses:.0f} poses) and pose_dt / integration_dt "
                              f"({steps:.0f} steps) must each be at most {MAX_POSES}")


@dataclass
class LabelConfig:
    """How collision checks become labels."""

    collision_free_threshold: float = 4.0
    """An angle is collision-free when its last free pose is at least this far away, metres."""
    min_check_x: float = 0.05
    """Perception checks skip poses with x at or below this, metres (the paper's rule)."""

    def validate(self, prefix: str) -> None:
        positive(self, "collision_free_threshold", prefix)
        non_negative(self, "min_check_x", prefix)


@dataclass
class GenerateConfig:
    """Everything `depthnav generate` needs; the data-affecting part is stored in every file."""

    samples: int = 10000
    """Number of samples (scenes) in the dataset."""
    seed: int = 0
    """Run seed; each sample's generator is spawned from (seed, split, index)."""
    split: Literal["train", "test"] = "train"
    """Which split: the same seed gives disjoint scenes for train and test."""
    renderer: Literal["gl", "raycast", "analytic"] = "analytic"
    """Depth renderer: analytic (the default), a compiled closed-form ray caster exact for every
    depthnav primitive, with raycast's images (to 1e-5 m) at many times its speed; raycast
    (mj_multiRay, no OpenGL); or gl, MuJoCo's offscreen OpenGL renderer."""
    block_size: int = 50
    """Samples per work unit; also the unit of resumption. Part of the data's identity."""
    compression_level: int = 3
    """gzip level (0-9) of the depth images. Measured on these images: level 3 compresses in half
    the time of level 4 for files about 30% larger (roughly 2 kB per image)."""
    noise: str = "none"
    """Sensor noise on the stored images: a preset (none, kinect, kinect_heavy) or a noise YAML
    file. The labels come from the clean image and geometry; the pixel statistics from the
    stored (noisy) images. Sample i's noise is keyed by (seed, split, i). Checked when a file is
    generated (a model carrying this config needs no noise file where it is used)."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    labels: LabelConfig = field(default_factory=LabelConfig)

    def validate(self) -> None:
        positive(self, "samples", "")
        if self.samples > MAX_SAMPLES:
            raise ConfigError(f"samples ({self.samples}) must be at most {MAX_SAMPLES:,}; split larger "
                              "datasets into several files")
        non_negative(self, "seed", "")
        positive(self, "block_size", "")
        if not 0 <= self.compression_level <= 9:
            raise ConfigError(f"compression_level ({self.compression_level}) must be in 0..9")
        self.robot.validate("robot.")
        self.camera.validate("camera.")
        self.scene.validate("scene.")
        self.trajectory.validate("trajectory.")
        self.labels.validate("labels.")
        validate_embodiment(self)
        check_backdrop(self)


def validate_embodiment(cfg: Any) -> None:
    """Checks across the embodiment sections of ``cfg`` (a GenerateConfig): a camera above the
    robot's top must look down enough to see the floor ahead (a mast camera looking level over the
    robot's own body would see nothing the PiPS check could use)."""
    robot, camera = cfg.robot, cfg.camera
    if camera.mount_z >= robot.height and camera.pitch <= 0.0:
        raise ConfigError(f"camera.mount_z ({camera.mount_z}) is above robot.height ({robot.height}) with the camera "
                          "level or looking up; tilt it down (camera.pitch > 0) or lower it")


def embodiment_of(cfg: GenerateConfig) -> dict[str, Any]:
    """The embodiment sections of a generation config as plain dicts."""
    full = to_dict(cfg)
    return {section: full[section] for section in EMBODIMENT_SECTIONS}


def embodiment_differences(a: GenerateConfig, b: GenerateConfig) -> list[str]:
    """Dotted keys of the embodiment sections where ``a`` and ``b`` differ, as ``key a vs b``."""
    out = []
    ea, eb = embodiment_of(a), embodiment_of(b)
    for section in EMBODIMENT_SECTIONS:
        for key, value in ea[section].items():
            other = eb[section].get(key)
            same = (math.isclose(value, other, rel_tol=1e-9, abs_tol=1e-12)
                    if isinstance(value, float) and isinstance(other, (int, float)) else value == other)
            if not same:
                out.append(f"{section}.{key} {value!r} vs {other!r}")
    return out
