"""Barrel forests: seeded rejection sampling of barrels in a spawn zone that leaves start and goal
clear. Frame: the robot starts at the origin heading +x; the goal is 8 m ahead."""

from __future__ import annotations

import numpy as np

from depthnav.config import ForestConfig, RobotConfig, SceneConfig
from depthnav.scene import sample_obstacles

SCENE_KEYS = {"sparse": 0, "dense": 1}


def scene_rng(seed: int, density: str, barrels: int, scene: int) -> np.random.Generator:
    """The generator of one scene: depends on (seed, density, barrel count, scene index) only."""
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(SCENE_KEYS[density], barrels, scene)))


def sample_forest(cfg: ForestConfig, robot: RobotConfig, barrels: int, rng: np.random.Generator,
                  dense: bool = False) -> np.ndarray:
    """(barrels, 4) obstacles (x, y, radius, height) with centres at least min_spacing apart.

    Raises:
        DepthnavError: when the barrels cannot be placed with the spacing.
    """
    scene = SceneConfig(
        n_cans=barrels, can_radius=(cfg.barrel_radius, cfg.barrel_radius),
        can_height=(cfg.barrel_height, cfg.barrel_height),
        x_range=cfg.dense_spawn_x if dense else cfg.spawn_x, y_range=cfg.dense_spawn_y if dense else cfg.spawn_y,
        min_spacing=max(cfg.min_spacing - 2 * cfg.barrel_radius, 0.0), robot_clearance=0.1,
        max_attempts=cfg.max_attempts)
    return sample_obstacles(scene, robot, rng)
