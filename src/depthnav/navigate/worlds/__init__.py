"""The worlds the robot drives through, by name: the registry that turns a navigation config and
an episode's index into its :class:`~depthnav.navigate.geometry.World`.

- ``forest``: the paper's barrel forest (:mod:`.forest`).
- ``sector_sparse`` / ``sector_dense``: the Sector Worlds (:mod:`.sector`).
- a YAML world file (:mod:`.world_file`), e.g. a run's ``episodes.yaml``.

Static layouts (a sector world, a world file) are built once per process and kept.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np

from depthnav.config import NavigateConfig, RobotConfig, dump_yaml
from depthnav.errors import DepthnavError
from depthnav.navigate.geometry import World
from depthnav.navigate.routing.route import known_path
from depthnav.navigate.worlds.forest import forest_world, sample_forest, scene_rng
from depthnav.navigate.worlds.sector import SectorLayout, build_layout, sector_pair
from depthnav.navigate.worlds.world_file import FileWorld, load_world_file

BUILT_IN = ("forest", "sector_sparse", "sector_dense")

_LAYOUTS: dict[str, Any] = {}


def _cached(key: str, make: Callable[[], Any]) -> Any:
    """A per-process memo of static layouts."""
    if key not in _LAYOUTS:
        _LAYOUTS[key] = make()
    return _LAYOUTS[key]


def is_file_world(name: str) -> bool:
    """Whether ``name`` names a YAML world file rather than a built-in world."""
    return name not in BUILT_IN


def check_world_name(name: str) -> None:
    """Refuse an unknown world in one line."""
    if name in BUILT_IN:
        return
    if not name.lower().endswith((".yaml", ".yml")):
        raise DepthnavError(f"unknown world {name!r}; use {', '.join(BUILT_IN)} or a YAML world file (.yaml)")
    if not Path(name).exists():
        raise DepthnavError(f"world file {name} does not exist; give a YAML world file or one of "
                            f"{', '.join(BUILT_IN)}")


def world_episodes(cfg: NavigateConfig, robot: RobotConfig) -> int:
    """Episodes per planner in a sector or file world (the forest's are scenes x barrel counts)."""
    if cfg.world.startswith("sector_"):
        return cfg.sector.pairs
    return len(file_world(cfg, robot).episodes)


def file_world(cfg: NavigateConfig, robot: RobotConfig) -> FileWorld:
    """The world file ``cfg.world``, loaded once per process."""
    return _cached(f"file:{cfg.world}:{robot.radius}:{robot.safety_expansion}:{cfg.planner.route.resolution}:"
                   f"{cfg.goal_tolerance}",
                   lambda: load_world_file(Path(cfg.world), robot, cfg.planner.route.resolution, cfg.goal_tolerance))


def sector_layout(cfg: NavigateConfig, robot: RobotConfig) -> SectorLayout:
    """The static layout of the sector world ``cfg.world``, built once per process."""
    return _cached(f"{cfg.world}:{dump_yaml(cfg.sector)}:{robot.radius}:{robot.safety_expansion}:"
                   f"{cfg.planner.route.resolution}",
                   lambda: build_layout(cfg.world, cfg.sector, robot, cfg.planner.route.resolution))


def episode_world(cfg: NavigateConfig, robot: RobotConfig, density: str, barrels: int, scene: int) -> World:
    """The world of one episode: a forest scene (density, barrel count, scene index), or pair
    ``scene`` of a sector or file world. The start heading of a sector episode points along the
    first leg of the global path on the map."""
    if cfg.world == "forest":
        b = sample_forest(cfg.forest, robot, barrels, scene_rng(cfg.seed, density, barrels, scene), density == "dense")
        return forest_world(cfg.forest, b)
    if cfg.world.startswith("sector_"):
        layout = sector_layout(cfg, robot)
        a, g = sector_pair(len(layout.centres), cfg.seed, scene)
        start, goal = layout.centres[a], layout.centres[g]
        world = World(cfg.world, layout.bounds, layout.solids, layout.walls, (float(start[0]), float(start[1]), 0.0),
                      (float(goal[0]), float(goal[1])), kinds=list(layout.kinds), objects=list(layout.objects),
                      wall_size=(cfg.sector.wall_thickness, cfg.sector.wall_height))
        return _face_route(world, cfg, robot)
    return file_world(cfg, robot).episode_world(scene)


def _face_route(world: World, cfg: NavigateConfig, robot: RobotConfig) -> World:
    path = known_path(world, robot, cfg.planner.route.resolution, cfg.planner.route.clearance)
    d = path[1] - path[0]
    world.start = (world.start[0], world.start[1], float(np.arctan2(d[1], d[0])))
    return world
