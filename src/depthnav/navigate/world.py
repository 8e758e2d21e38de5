"""Navigation worlds: what the robot drives through, as solids (see :mod:`depthnav.objects`).

- ``forest``: the paper's barrel forest (seeded rejection sampling of barrels in a spawn zone that
  leaves start and goal clear), 10 x 6 m, walls around it. Start at the origin heading +x, goal
  8 m ahead; the global path is the straight line and the local planners aim at the goal itself.
- ``sector_sparse`` / ``sector_dense``: the Sector Worlds (:mod:`depthnav.navigate.sector`).
- a YAML world file (:mod:`depthnav.navigate.world_file`).

A :class:`World` is one episode's world: every solid (walls included), the walls alone (the map
the robot knows, as a building's floor plan is known), the start pose and the goal.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from depthnav import objects
from typing import TYPE_CHECKING

from depthnav.config import ForestConfig, RobotConfig, SceneConfig
from depthnav import rng as streams
from depthnav.errors import DepthnavError
from depthnav.scene import sample_obstacles

if TYPE_CHECKING:
    from depthnav.config import NavigateConfig

BUILT_IN = ("forest", "sector_sparse", "sector_dense")


@dataclass
class World:
    """One episode's world, metres and radians, world frame."""

    name: str
    bounds: tuple[float, float, float, float]
    """(x_min, x_max, y_min, y_max): the floor inside the boundary walls."""
    solids: np.ndarray
    """(n, 8) every solid the robot can hit (objects and walls)."""
    walls: np.ndarray
    """(m, 8) the walls alone: the map the robot knows."""
    start: tuple[float, float, float]
    """Start pose (x, y, heading)."""
    goal: tuple[float, float]
    """Goal position (x, y)."""
    direct: bool = False
    """True: the local planners aim at the goal itself (the barrel forest), not at a carrot on
    the global path."""
    kinds: list[str] = field(default_factory=list)
    """The kind of every object (walls excluded), for the pictures and the counts."""


@dataclass
class Layout:
    """The static part of a world: its floor, walls and objects."""

    name: str
    bounds: tuple[float, float, float, float]
    """(x_min, x_max, y_min, y_max) of the floor, metres."""
    walls: np.ndarray
    """(m, 8) boundary and interior walls."""
    objects: list[np.ndarray]
    """Each object's (k, 8) solids."""
    kinds: list[str]
    """Each object's kind."""

    @property
    def solids(self) -> np.ndarray:
        """(n, 8) the objects' solids, then the walls'."""
        return np.concatenate(self.objects + [self.walls]) if self.objects else self.walls


def boundary_walls(bounds: tuple[float, float, float, float], thickness: float, height: float) -> np.ndarray:
    """(4, 8) walls just outside ``bounds``, closed at the corners."""
    x0, x1, y0, y1 = bounds
    t = thickness
    return np.concatenate([
        objects.wall(x0 - t, y0 - t / 2, x1 + t, y0 - t / 2, t, height),
        objects.wall(x0 - t, y1 + t / 2, x1 + t, y1 + t / 2, t, height),
        objects.wall(x0 - t / 2, y0, x0 - t / 2, y1, t, height),
        objects.wall(x1 + t / 2, y0, x1 + t / 2, y1, t, height)])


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
    solids = np.concatenate(cans + [walls]) if cans else walls
    return World("forest", bounds, solids, walls, (0.0, 0.0, 0.0), (float(cfg.goal[0]), float(cfg.goal[1])),
                 direct=True, kinds=["can"] * len(cans))


_LAYOUTS: dict[str, object] = {}


def _cached(key: str, make):  # noqa: ANN001, ANN202 - a tiny per-process memo of static layouts
    if key not in _LAYOUTS:
        _LAYOUTS[key] = make()
    return _LAYOUTS[key]


def is_file_world(name: str) -> bool:
    """Whether ``world`` names a YAML world file rather than a built-in world."""
    return name not in BUILT_IN


def check_world_name(name: str) -> None:
    """Refuse an unknown world in one line."""
    from pathlib import Path

    if name in BUILT_IN:
        return
    if not name.lower().endswith((".yaml", ".yml")):
        raise DepthnavError(f"unknown world {name!r}; use {', '.join(BUILT_IN)} or a YAML world file (.yaml)")
    if not Path(name).exists():
        raise DepthnavError(f"world file {name} does not exist; give a YAML world file or one of "
                            f"{', '.join(BUILT_IN)}")


def world_episodes(cfg: "NavigateConfig", robot: RobotConfig) -> int:
    """Episodes per planner in a sector or file world (the forest's are scenes x barrel counts)."""
    if cfg.world.startswith("sector_"):
        return cfg.sector.pairs
    return len(_file_world(cfg, robot).episodes)


def _file_world(cfg: "NavigateConfig", robot: RobotConfig):  # noqa: ANN202
    from pathlib import Path

    from depthnav.navigate.world_file import load_world_file

    return _cached(f"file:{cfg.world}:{robot.radius}:{robot.safety_expansion}:{cfg.planner.global_resolution}",
                   lambda: load_world_file(Path(cfg.world), robot, cfg.planner.global_resolution))


def sector_layout(cfg: "NavigateConfig", robot: RobotConfig):  # noqa: ANN201
    from depthnav.config import dump_yaml
    from depthnav.navigate.sector import build_layout

    return _cached(f"{cfg.world}:{dump_yaml(cfg.sector)}:{robot.radius}:{robot.safety_expansion}:"
                   f"{cfg.planner.global_resolution}",
                   lambda: build_layout(cfg.world, cfg.sector, robot, cfg.planner.global_resolution))


def episode_world(cfg: "NavigateConfig", robot: RobotConfig, density: str, barrels: int, scene: int) -> World:
    """The world of one episode: a forest scene (density, barrel count, scene index), or pair
    ``scene`` of a sector or file world. The start heading of a sector episode points along the
    first leg of the global path on the map."""
    if cfg.world == "forest":
        b = sample_forest(cfg.forest, robot, barrels, scene_rng(cfg.seed, density, barrels, scene), density == "dense")
        return forest_world(cfg.forest, b)
    if cfg.world.startswith("sector_"):
        from depthnav.navigate.sector import sector_pair

        layout = sector_layout(cfg, robot)
        a, g = sector_pair(len(layout.centres), cfg.seed, scene)
        start, goal = layout.centres[a], layout.centres[g]
        world = World(cfg.world, layout.bounds, layout.solids, layout.walls, (float(start[0]), float(start[1]), 0.0),
                      (float(goal[0]), float(goal[1])), kinds=list(layout.kinds))
        return _face_route(world, cfg, robot)
    fw = _file_world(cfg, robot)
    (sx, sy, sh), goal = fw.episodes[scene]
    return World(fw.name, fw.bounds, fw.solids, fw.walls, (sx, sy, sh), goal, kinds=list(fw.kinds))


def _face_route(world: World, cfg: "NavigateConfig", robot: RobotConfig) -> World:
    from depthnav.navigate.route import known_path

    path = known_path(world, robot, cfg.planner.global_resolution, cfg.planner.path_clearance)
    d = path[1] - path[0]
    world.start = (world.start[0], world.start[1], float(np.arctan2(d[1], d[0])))
    return world
