"""Labels: how far the robot gets along each departure angle before its first collision."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class AngleLabels:
    """One checker's labels for one sample.

    Attributes:
        last_free_index: (n_angles,) int16 index of the last pose before the first collision
            (n_poses - 1 when the whole trajectory is free; -1 when even the start collides).
        last_free_pose: (n_angles, 3) float32 that pose (x, y, heading), metres and radians
            (the start pose (0, 0, 0) when the index is -1).
        distance: (n_angles,) float32 Euclidean distance of that pose from the body origin, metres.
    """

    last_free_index: np.ndarray
    last_free_pose: np.ndarray
    distance: np.ndarray


def first_collision(collides: np.ndarray) -> np.ndarray:
    """(n,) int index of each trajectory's first colliding pose, n_poses when it never collides.

    Args:
        collides: (n, n_poses) bool, True where the pose collides.
    """
    collides = np.asarray(collides, dtype=bool)
    return np.where(collides.any(axis=1), collides.argmax(axis=1), collides.shape[1])


def label_from_collisions(collides: np.ndarray, poses: np.ndarray) -> AngleLabels:
    """Truncate each trajectory at its first colliding pose.

    Args:
        collides: (n_angles, n_poses) bool, True where the pose collides.
        poses: (n_angles, n_poses, 3) poses (x, y, heading).
    """
    n_angles = collides.shape[0]
    last = first_collision(collides) - 1
    pose = poses[np.arange(n_angles), np.maximum(last, 0)].copy()
    pose[last < 0] = 0.0
    distance = np.hypot(pose[:, 0], pose[:, 1])
    return AngleLabels(last.astype(np.int16), pose.astype(np.float32), distance.astype(np.float32))


def collision_free(distance: np.ndarray, threshold: float) -> np.ndarray:
    """bool array like ``distance``: True where the angle's free distance reaches ``threshold``."""
    return np.asarray(distance) >= threshold
