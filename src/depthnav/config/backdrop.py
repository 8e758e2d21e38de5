"""The backdrop of a generated scene (``scene.backdrop``): room walls behind and beside the objects.

``scene.backdrop: none`` (the default) is the paper's open floor. ``walls`` adds up to three long
walls in the robot's start frame, each present with its probability: a back wall facing the
robot (its near face at x = d) and a wall on either side parallel to x (near faces at y = d and
y = -d), each d drawn on its own from the ranges here. :mod:`depthnav.backdrop` places them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from depthnav.config.loader import Range, check_range, positive
from depthnav.errors import ConfigError

BACKDROP_WALLS = ("back", "left", "right")
"""The walls of a backdrop, in the order of their rows in ``scene/backdrop``."""


@dataclass
class WallsConfig:
    """Where the backdrop walls may stand (``scene.backdrop: walls``), in the robot's start frame.

    A wall never comes within ``scene.min_spacing`` of an object's footprint nor within
    ``scene.robot_clearance`` of the robot's safety-expanded start footprint: its distance is
    uniform over the part of its range where it keeps those gaps, and the wall is left out when
    none of the range does. The defaults put each wall within the camera's 5 m for part of the
    range (the back wall is seen nearer than 4.9 m ahead, a side wall nearer than about 2.45 m
    to the side), and a side wall nearer than about 2.1 m is reached by the outer trajectories.
    """

    back_distance: Range = (2.5, 8.0)
    """Uniform range of the back wall's near face ahead of the robot (x), metres."""
    side_distance: Range = (1.0, 5.0)
    """Uniform range of each side wall's near face to the robot's side (|y|), metres; the left
    and right walls are drawn apart."""
    back_probability: float = 0.8
    """Chance that a scene has the back wall."""
    side_probability: float = 0.5
    """Chance that a scene has each side wall (left and right drawn apart)."""
    height: float = 2.5
    """Height of every wall, metres."""
    thickness: float = 0.1
    """Thickness of every wall, metres."""

    def validate(self, prefix: str) -> None:
        for name in ("back_distance", "side_distance"):
            check_range(self, name, prefix, positive=True)
        for name in ("back_probability", "side_probability"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"{prefix}{name} ({value}) must be a probability in [0, 1]; 1 puts the wall "
                                  "in every scene, 0 in none")
        positive(self, "height", prefix)
        positive(self, "thickness", prefix)


def check_backdrop(cfg: Any) -> None:
    """Checks of ``cfg`` (a GenerateConfig) across its scene and robot: with walls on, each wall's
    range must reach beyond the robot's start clearance, else the wall could never stand."""
    scene = cfg.scene
    if not scene.has_backdrop:
        return
    clear = cfg.robot.radius + cfg.robot.safety_expansion + scene.robot_clearance
    for name in ("back_distance", "side_distance"):
        low, high = getattr(scene.walls, name)
        if high <= clear:
            raise ConfigError(f"scene.walls.{name} [{low}, {high}] lies inside the robot's start clearance "
                              f"({clear:.3f} m: robot.radius + robot.safety_expansion + scene.robot_clearance), "
                              "so the wall never stands; raise it")
    if cfg.robot.floor_tolerance >= scene.walls.height:
        raise ConfigError(f"scene.walls.height ({scene.walls.height}) must exceed robot.floor_tolerance "
                          f"({cfg.robot.floor_tolerance}), or the robot drives through the walls")
