"""The paper's barrel forest: seeded rejection sampling of barrels in a spawn zone that leaves
start and goal clear, 10 x 6 m, walled in. Start at the origin heading +x, goal 8 m ahead; the
global path is the straight line and the local planners aim at the goal itself."""

from __future__ import annotations

import numpy as np

from depthnav import objects
from depthnav import rng as streams
from depthnav.config import ForestConfig, RobotConfig, SceneConfig
from depthnav.errors import DepthnavError
from depthnav.navigate.geometry import World, boundary_walls, with_walls
from depthnav.scene import sample_obstacles


def scene_rng(seed: int, density: str, barrels: int, scene: int) -> np.random.Generator:
    """The generator of one scene: depends on (seed, density, barrel count, scene index) only."""
    return streams.generator(f"forest/{density}", seed, barrels, scene)


def sample_forest(cfg: ForestConfig, robot: RobotConfig, barrels: int, rng: np.random.Generator,
                  dense: bool = False) -> np.ndarray:
    """(barrels, 4) obstacles (x, y, radius, height) with centres at least min_spacing apart.

    Raises:
        DepthnavError: when the barrels cannot be placed with the spacing (in navigate's keys).
    """
    zone = "dense_spawn" if dense else "spawn"
    xs, ys = getattr(cfg, f"{zone}_x"), getattr(cfg, f"{zone}_y")
    scene = SceneConfig(
        n_cans=barrels, can_radius=(cfg.barrel_radius, cfg.barrel_radius),
        can_height=(cfg.barrel_height, cfg.barrel_height), x_range=xs, y_range=ys,
        min_spacing=max(cfg.min_spacing - 2 * cfg.barrel_radius, 0.0), robot_clearance=0.1,
        max_attempts=cfg.max_attempts)
    try:
        return sample_obstacles(scene, robot, rng)
    except DepthnavError:
        raise DepthnavError(
            f"cannot place {barrels} barrels {cfg.min_spacing} m apart in forest.{zone}_x {list(xs)} x "
            f"forest.{zone}_y {list(ys)} m ({'the k sweep' if dense else 'the barrel-count'} forest) after "
            f"{cfg.max_attempts} draws; lower --barrels or forest.min_spacing, or widen forest.{zone}_x/"
            f"{zone}_y") from None


def forest_world(cfg: ForestConfig, barrels: np.ndarray) -> World:
    """The barrel forest around ``barrels`` (n, 4) (x, y, radius, height), walled in."""
    bounds = cfg.bounds
    walls = boundary_walls(bounds, cfg.wall_thickness, cfg.wall_height)
    cans = [objects.cylinder(x, y, r, h) for x, y, r, h in np.asarray(barrels, dtype=float).reshape(-1, 4)]
    solids = with_walls(cans, walls)
    return World("forest", bounds, solids, walls, (0.0, 0.0, 0.0), (float(cfg.goal[0]), float(cfg.goal[1])),
                 direct=True, kinds=["can"] * len(cans), objects=cans,
                 wall_size=(cfg.wall_thickness, cfg.wall_height))
