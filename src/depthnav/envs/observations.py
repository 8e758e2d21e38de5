"""The observation: what the robot senses at a replanning, as a ``Dict`` of

- ``depth``: (H, W) float32 metres, the image navigate's planner gets (the renderer's, with the
  sensor noise); a pixel without a return (NaN in the dataset and to the planners) is written
  ``+inf`` by default (``no_return="inf"``: then ``np.where(np.isinf(d), np.nan, d)`` is the
  planner's image bit for bit), or left NaN (``no_return="nan"``);
- ``goal``: (2,) float32 metres, what the planners aim at (the goal in the forest, the carrot on
  the global path elsewhere) in the robot frame (x forward, y left), within the diagonal of the
  world's floor;
- ``velocity``: (2,) float32, the speed (m/s) and turn rate (rad/s) the next plan starts from.

Why ``+inf``: a NaN is in no ``Box`` (``Box.contains`` compares it, and every comparison with
NaN is false) and Gymnasium's ``check_env`` compares two seeded observations with ``np.allclose``,
for which NaN differs from NaN; ``+inf`` is inside ``Box(0, inf)``, equal to itself, and says the
same thing (nothing returned within the range).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from depthnav.envs.settings import EnvSettings

VELOCITY_MARGIN = 1.25
"""The velocity observation's bounds are the robot's limits times this (the integrator's
saturation overshoots them by about 2 % at the limits, and the family may briefly reverse)."""


class DepthBox(spaces.Box):
    """A ``Box`` whose members may hold NaN (a pixel without a return) where the rest is inside."""

    def contains(self, x: Any) -> bool:
        if not isinstance(x, np.ndarray) or x.shape != self.shape or not np.can_cast(x.dtype, self.dtype):
            return False
        known = ~np.isnan(x)
        return bool(np.all((x >= self.low)[known]) and np.all((x <= self.high)[known]))


def observation_space(settings: EnvSettings) -> spaces.Dict:
    """The ``Dict`` of depth, goal and velocity."""
    cam, robot = settings.embodiment.camera, settings.embodiment.robot
    box = DepthBox if settings.env.no_return == "nan" else spaces.Box
    limits = VELOCITY_MARGIN * np.array([robot.max_speed, robot.max_turn_rate], np.float32)
    return spaces.Dict({
        "depth": box(0.0, np.inf, (cam.height, cam.width), np.float32),
        "goal": spaces.Box(-settings.extent, settings.extent, (2,), np.float32),
        "velocity": spaces.Box(-limits, limits, dtype=np.float32),
    })


def robot_frame(point: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """(2,) float32: the world ``point`` (2,) seen from ``pose`` (x, y, heading), metres."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = float(point[0]) - pose[0], float(point[1]) - pose[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy], np.float32)


def observation(depth: np.ndarray, pose: tuple[float, float, float], v: float, w: float, target: np.ndarray,
                no_return: str) -> dict[str, np.ndarray]:
    """The observation of a state: a fresh copy of the image (no return as ``no_return`` says),
    the target in the robot frame, (v, w)."""
    image = np.array(depth, dtype=np.float32, copy=True)
    if no_return == "inf":
        image[np.isnan(image)] = np.inf
    return {"depth": image, "goal": robot_frame(target, pose), "velocity": np.array([v, w], np.float32)}
