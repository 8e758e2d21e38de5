"""The exact collision check of the robot's upright cylinder against solids."""

from __future__ import annotations

import math

import numpy as np

from depthnav.objects.geometry import in_band
from depthnav.objects.solids import CYLINDER, as_solids

class SolidChecker:
    """Exact checks of the robot's upright cylinder against solids.

    The robot's cylinder has ``radius`` and occupies z in [bottom, top]; at a pose it overlaps a
    solid when the solid reaches into (bottom, top) (:func:`in_band`) and the pose's (x, y) lies
    nearer than ``radius`` to the solid's footprint. These are the semantics of
    :class:`depthnav.collision.WorldChecker`, and for cylinders on the floor the arithmetic is the
    same too (squared centre distance against the squared sum of radii), so the answers are
    identical.
    """

    def __init__(self, radius: float, bottom: float, top: float) -> None:
        """Args:
            radius: the checked radius (the robot's plus the safety expansion), metres.
            bottom, top: the checked height band above the floor, metres.
        """
        assert radius > 0 and bottom < top, (radius, bottom, top)
        self.radius = float(radius)
        self.bottom = float(bottom)
        self.top = float(top)

    def check(self, poses: np.ndarray, solids: np.ndarray) -> np.ndarray:
        """Which poses collide.

        Args:
            poses: (..., 3) poses (x, y, heading), metres and radians (the heading is irrelevant).
            solids: (n, 8) solids.

        Returns:
            (...) bool, True where the robot's cylinder overlaps a solid.
        """
        poses = np.asarray(poses, dtype=np.float64)
        assert poses.shape[-1] == 3, poses.shape
        px = np.ascontiguousarray(poses[..., 0])
        py = np.ascontiguousarray(poses[..., 1])
        hit = np.zeros(px.shape, dtype=bool)
        solids = as_solids(solids)
        r2 = self.radius * self.radius
        for kind, x, y, _, _, a, b, yaw in solids[in_band(solids, self.bottom, self.top)].tolist():
            if kind == CYLINDER:
                reach = self.radius + a
                hit |= (px - x) ** 2 + (py - y) ** 2 < reach * reach
                continue
            c, s = math.cos(yaw), math.sin(yaw)
            dx, dy = px - x, py - y
            qx = np.maximum(np.abs(c * dx + s * dy) - a, 0.0)
            qy = np.maximum(np.abs(c * dy - s * dx) - b, 0.0)
            hit |= qx * qx + qy * qy < r2
        return hit
