"""Depth-sensor noise: the parameters of :mod:`depthnav.noise` and its presets.

A noise setting is a preset name (``none``, ``kinect``, ``kinect_heavy``) or a YAML file whose
``preset`` key (default ``none``) is the base its other keys override, e.g.::

    preset: kinect
    hole_rate: 0.01
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, fields, replace
from pathlib import Path

from depthnav.config.loader import did_you_mean, from_settings_file, key_line, non_negative, read_yaml, to_dict
from depthnav.errors import ConfigError


@dataclass
class NoiseConfig:
    """A Kinect-class structured-light depth sensor's errors; every scale 0 turns its term off."""

    axial: float = 0.0
    """Scale of the axial (along the ray) Gaussian noise of Nguyen et al. (2012); 1 is the Kinect v1's."""
    axial_base: float = 0.0012
    """Axial sigma at the near end, metres."""
    axial_quadratic: float = 0.0019
    """Growth of the axial sigma with the square of (depth - axial_offset), 1/m."""
    axial_offset: float = 0.4
    """Depth where the quadratic growth starts, metres."""
    axial_angle: float = 0.0001
    """Incidence term: axial_angle / sqrt(z) * theta^2 / (pi/2 - theta)^2, metres x sqrt(metres)."""
    lateral: float = 0.0
    """Scale of the lateral (pixel position) noise; 1 is the Kinect v1's."""
    lateral_base: float = 0.2
    """Lateral sigma at normal incidence, pixels of this image (0.8 px at 640x480 over 4)."""
    lateral_angle: float = 0.00875
    """Incidence term of the lateral sigma: lateral_angle * theta / (pi/2 - theta), pixels."""
    max_incidence: float = 1.45
    """Incidence angles are capped here (radians, about 83 degrees) so grazing surfaces stay finite."""
    baseline: float = 0.075
    """Projector-camera baseline, metres (Kinect v1: 7.5 cm)."""
    disparity_step: float = 0.0
    """Disparity quantisation step at the sensor's native width, pixels (Kinect v1: 1/8); 0 off."""
    native_width: int = 640
    """The sensor's native image width, pixels: the step scales by width / native_width."""
    shadow: float = 0.0
    """Scale of the projector's shadow beside each depth edge, whose width is the disparity
    difference baseline * fx * (1/z_near - 1/z_far) pixels; 0 off."""
    shadow_side: str = "right"
    """Image side of the foreground the shadow falls on (the projector is on the other side)."""
    edge_jump: float = 0.1
    """A depth step between neighbouring pixels of more than this is an edge, metres."""
    flying_rate: float = 0.0
    """Probability that an edge pixel reads a mix of the two surfaces (a flying pixel)."""
    hole_rate: float = 0.0
    """Probability per pixel of a hole's centre (no return)."""
    hole_radius: int = 1
    """Holes are squares of side 2 * hole_radius + 1 pixels."""

    def validate(self, prefix: str = "noise.") -> None:
        for f in fields(self):
            if f.name != "shadow_side":
                non_negative(self, f.name, prefix)
        for name in ("flying_rate", "hole_rate"):
            if getattr(self, name) > 1:
                raise ConfigError(f"{prefix}{name} is a probability; got {getattr(self, name)} (use 0..1)")
        if not 0 < self.max_incidence < math.pi / 2:
            degrees = (f" ({self.max_incidence:g} degrees is {math.radians(self.max_incidence):.4g} rad)"
                       if 1 < self.max_incidence < 90 else "")
            raise ConfigError(f"{prefix}max_incidence must be in (0, pi/2) radians; got {self.max_incidence}{degrees}")
        if self.shadow_side not in ("left", "right"):
            raise ConfigError(f"{prefix}shadow_side must be left or right; got {self.shadow_side!r}")
        if self.hole_radius > 10:
            raise ConfigError(f"{prefix}hole_radius must be at most 10 pixels; got {self.hole_radius}")
        if self.native_width < 1:
            raise ConfigError(f"{prefix}native_width must be at least 1 pixel; got {self.native_width}")

    @property
    def active(self) -> bool:
        """False when every term is off (the image passes through unchanged)."""
        return any((self.axial, self.lateral, self.disparity_step, self.shadow, self.flying_rate, self.hole_rate))


PRESETS: dict[str, NoiseConfig] = {
    "none": NoiseConfig(),
    # Kinect v1 as published: Nguyen et al.'s axial and lateral noise, 1/8-pixel disparity steps,
    # the projector's shadow, a few flying pixels at edges and sparse small holes.
    "kinect": NoiseConfig(axial=1.0, lateral=1.0, disparity_step=0.125, shadow=1.0, flying_rate=0.3,
                          hole_rate=0.001, hole_radius=1),
    # A worn or badly lit sensor: twice the noise, coarser disparity, wider shadows, more holes.
    "kinect_heavy": NoiseConfig(axial=2.0, lateral=2.0, disparity_step=0.25, shadow=1.5, flying_rate=0.6,
                                hole_rate=0.004, hole_radius=1),
}


def resolve_noise(spec: str, option: str = "--noise") -> NoiseConfig:
    """The noise setting ``spec`` names: a preset, or a YAML file (``preset`` plus overrides)."""
    if spec in PRESETS:
        return replace(PRESETS[spec])
    path = Path(spec)
    if not path.is_file():
        raise ConfigError(f"{option} {spec!r} is neither a preset ({', '.join(PRESETS)}) nor a YAML file")
    data = read_yaml(path, "noise file")
    base = data.get("preset", "none")
    if not isinstance(base, str) or base not in PRESETS:
        raise ConfigError(f"{path}:{key_line(data, ('preset',))}: preset must be one of {', '.join(PRESETS)}; "
                          f"got {base!r}{did_you_mean(base, PRESETS) if isinstance(base, str) else ''}")
    return from_settings_file(NoiseConfig, data, path, "noise.", to_dict(PRESETS[base]), besides=("preset",))


def noise_seed(seed: int | None, noise: str) -> int:
    """The ``--noise-seed`` to use (0 when not given), refused when negative and warned about on
    stderr when given without a ``--noise`` for it to seed."""
    if seed is None:
        return 0
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"--noise-seed must be a non-negative integer; got {seed}")
    if all(s.strip() in ("", "none") for s in noise.split(",")):
        print(f"warning: --noise-seed {seed} has nothing to seed without --noise; it is ignored", file=sys.stderr)
    return seed


def noise_label(spec: str) -> str:
    """The name tables and file names use for a noise setting: the preset or the file's stem."""
    return spec if spec in PRESETS else Path(spec).stem


def noise_labels(specs: list[str]) -> dict[str, str]:
    """Each of ``specs``' table label: :func:`noise_label`, or the path as given where two
    settings would share a label (a/kinect.yaml and b/kinect.yaml), so no two columns collide."""
    short = [noise_label(s) for s in specs]
    return {s: label if short.count(label) == 1 else s for s, label in zip(specs, short)}
