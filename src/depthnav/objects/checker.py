"""The exact collision check of the robot's upright cylinder against solids."""

from __future__ import annotations

import numpy as np

from depthnav.objects.kernels import broad_phase, check_poses, same_values
from depthnav.objects.solids import as_solids


class SolidChecker:
    """Exact checks of the robot's upright cylinder against solids.

    The robot's cylinder has ``radius`` and occupies z in [bottom, top]; at a pose it overlaps a
    solid when the solid reaches into (bottom, top) (:func:`in_band`) and the pose's (x, y) lies
    nearer than ``radius`` to the solid's footprint. These are the semantics of
    :class:`depthnav.collision.WorldChecker`, and for cylinders on the floor the arithmetic is the
    same too (squared centre distance against the squared sum of radii), so the answers are
    identical. A compiled kernel tests each pose only against the solids near it (a uniform grid
    built once per solids array, see :mod:`depthnav.objects.kernels`), with the same float
    expressions as the plain loop over every solid, so the answers are the same bit for bit.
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
        self._cache: tuple[np.ndarray, tuple[np.ndarray, ...]] | None = None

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
        flat = poses.reshape(-1, 3)  # a view where it can be: the kernel takes any strides
        hit = np.empty(flat.shape[0], dtype=np.bool_)
        check_poses(flat, self.radius, *self._broad_phase(solids), hit)
        return hit.reshape(poses.shape[:-1])

    def _broad_phase(self, solids: np.ndarray) -> tuple[np.ndarray, ...]:
        """The broad phase of ``solids`` (:func:`depthnav.objects.kernels.broad_phase`), kept for
        the last solids given: the bumper checks one pose at a time against the same world."""
        solids = np.ascontiguousarray(as_solids(solids))
        cached = self._cache  # one read: the pair is replaced whole, never edited
        if cached is not None and cached[0].shape == solids.shape and same_values(cached[0], solids):
            return cached[1]
        phase = broad_phase(solids, self.radius, self.bottom, self.top)
        self._cache = (solids.copy(), phase)
        return phase
