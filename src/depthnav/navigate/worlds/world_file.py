"""World files: a user's own world in YAML, checked before any episode runs, and the
``episodes.yaml`` a navigate run writes of the worlds it drove, which replays them exactly.

```yaml
name: my_lab                     # optional
bounds: {x: [0, 10], y: [0, 8]}  # metres: the floor; walls are built around it
wall_thickness: 0.1              # optional, metres
wall_height: 1.0                 # optional, metres
direct: false                    # optional: true aims the local planners at the goal itself (no global path)
walls:                           # interior walls: part of the map the robot knows
  - {x0: 5, y0: 0, x1: 5, y1: 3.5}
objects:                         # unknown to the robot: it sees them with its camera
  - {kind: box, x: 2, y: 2, length: 0.6, width: 0.4, height: 0.8, yaw: 0.3}
  - {kind: table, x: 7, y: 6, length: 1.2, width: 0.7, height: 0.42}
episodes:                        # start (x, y, heading) and goal (x, y), metres and radians
  - {start: [1, 1, 0], goal: [9, 7]}
  - start: [1, 7, 0]             # an episode may bring its own objects (replacing the file's)
    goal: [9, 1]
    objects: [{kind: can, x: 4, y: 4}]
    key: [5, 12]                 # optional: the (barrel count, scene) of its random streams
```

Object kinds and their keys are those of :func:`depthnav.objects.from_spec`; a wall or an
object may instead be given by its exact solids, ``{kind: can, solids: [[kind, x, y, z_bottom,
z_top, half_a, half_b, yaw], ...]}`` (the rows of :mod:`depthnav.objects`; walls without a kind),
as ``episodes.yaml`` does. Refused with one line naming the item: unknown keys, bad numbers,
objects that overlap each other or a wall, a start or goal outside the floor or inside an
obstacle, a goal the start cannot reach.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

from depthnav import objects
from depthnav.collision import checked_radius
from depthnav.config import RobotConfig, read_yaml
from depthnav.errors import DepthnavError
from depthnav.navigate.geometry import Layout, World, boundary_walls, with_walls
from depthnav.navigate.grid import OccupancyGrid
from depthnav.navigate.routing.astar import shortest_path

TOP_KEYS = ("name", "bounds", "wall_thickness", "wall_height", "direct", "walls", "objects", "episodes")
EPISODE_KEYS = ("start", "goal", "objects", "key")


@dataclass
class FileEpisode:
    """One episode of a world file, metres and radians."""

    start: tuple[float, float, float]
    goal: tuple[float, float]
    objects: list[np.ndarray] | None = None
    """The episode's own objects' (k, 8) solids (None: the file's)."""
    kinds: list[str] | None = None
    key: tuple[int, int] | None = None
    """The (barrel count, scene) indices of its random streams (None: (0, its index))."""


@dataclass
class FileWorld(Layout):
    """A world file's contents, checked: its layout and episodes."""

    episodes: list[FileEpisode] = field(default_factory=list)
    direct: bool = False
    """True: the local planners aim at the goal itself, not at a carrot on a global path."""
    wall_size: tuple[float, float] = (0.1, 1.0)
    """(thickness, height) of the boundary walls, metres."""

    def episode_world(self, index: int) -> World:
        """The world of episode ``index``."""
        e = self.episodes[index]
        objs = self.objects if e.objects is None else e.objects
        kinds = self.kinds if e.kinds is None else e.kinds
        return World(self.name, self.bounds, with_walls(objs, self.walls), self.walls, e.start, e.goal, direct=self.direct,
                     kinds=list(kinds), objects=list(objs), wall_size=self.wall_size, key=e.key)


def _numbers(value: Any, n: int, what: str) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n or isinstance(value, str):
        raise DepthnavError(f"{what} must be a list of {n} numbers; got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise DepthnavError(f"{what} must be a list of {n} finite numbers; got {value!r}")
        out.append(float(v))
    return tuple(out)


def _list(data: dict[str, Any], key: str, where: str) -> list[Any]:
    value = data.get(key) or []
    if not isinstance(value, list):
        raise DepthnavError(f"{where}: {key} must be a list")
    return value


def _raw_solids(value: Any, where: str) -> np.ndarray:
    """(m, 8) solids given row by row, each checked."""
    if not isinstance(value, list) or not value:
        raise DepthnavError(f"{where}: solids must be a non-empty list of [kind, x, y, z_bottom, z_top, half_a, "
                            "half_b, yaw] rows")
    rows = np.array([_numbers(row, 8, f"{where}: solids[{i}]") for i, row in enumerate(value)])
    kind, z0, z1, a, b = rows[:, 0], rows[:, 3], rows[:, 4], rows[:, 5], rows[:, 6]
    if not (np.isin(kind, (0, 1)).all() and (z0 >= 0).all() and (z1 > z0).all() and (a > 0).all()
            and ((kind == 0) | (b > 0)).all()):
        raise DepthnavError(f"{where}: each solid needs kind 0 (cylinder) or 1 (box), 0 <= z_bottom < z_top and "
                            "positive sizes")
    return rows


def _object(spec: Any, where: str) -> tuple[np.ndarray, str]:
    """One object (its solids and kind) from its spec or its exact solids."""
    if isinstance(spec, dict) and "solids" in spec:
        if set(spec) != {"kind", "solids"} or spec["kind"] not in objects.OBJECT_KINDS:
            raise DepthnavError(f"{where}: an object given by its solids is {{kind: <one of "
                                f"{', '.join(objects.OBJECT_KINDS)}>, solids: [[...], ...]}}")
        return _raw_solids(spec["solids"], where), str(spec["kind"])
    if not isinstance(spec, dict):
        raise DepthnavError(f"{where} must be a mapping with a kind, e.g. {{kind: box, x: 1, ...}}")
    return objects.from_spec(spec, where), str(spec.get("kind"))


def _objects(specs: list[Any], walls: np.ndarray, where: str,
             bounds: tuple[float, float, float, float]) -> tuple[list[np.ndarray], list[str]]:
    """Objects inside ``bounds`` (x0, x1, y0, y1 metres) that overlap neither each other nor a wall."""
    objs: list[np.ndarray] = []
    kinds: list[str] = []
    x0, x1, y0, y1 = bounds
    for i, spec in enumerate(specs):
        obj, kind = _object(spec, f"{where}object {i}")
        xy = np.asarray(obj, dtype=float).reshape(-1, 8)[:, 1:3]
        if not ((xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)).all():
            raise DepthnavError(f"{where}object {i} ({kind}) at ({xy[0, 0]:g}, {xy[0, 1]:g}) lies outside the world's "
                                f"bounds (x {x0:g} to {x1:g}, y {y0:g} to {y1:g} m); move it inside or widen bounds")
        for j, other in enumerate(objs):
            if objects.footprints_overlap(obj, other):
                raise DepthnavError(f"{where}objects {j} ({kinds[j]}) and {i} ({kind}) overlap; move one of them")
        if objects.footprints_overlap(obj, walls):
            raise DepthnavError(f"{where}object {i} ({kind}) overlaps a wall; move it")
        objs.append(obj)
        kinds.append(kind)
    return objs, kinds


def _floor(data: dict[str, Any], where: str) -> tuple[tuple[float, float, float, float], float, float]:
    """(bounds, wall thickness, wall height) of a world file, checked."""
    b = data.get("bounds")
    if not isinstance(b, dict) or set(b) != {"x", "y"}:
        raise DepthnavError(f"{where}: bounds must be {{x: [x_min, x_max], y: [y_min, y_max]}} in metres")
    x0, x1 = _numbers(b["x"], 2, f"{where}: bounds.x")
    y0, y1 = _numbers(b["y"], 2, f"{where}: bounds.y")
    if not (x0 < x1 and y0 < y1) or max(x1 - x0, y1 - y0) > 200:
        raise DepthnavError(f"{where}: bounds must have x_min < x_max and y_min < y_max, at most 200 m wide")
    size = []
    for key, default, top in (("wall_thickness", 0.1, 10), ("wall_height", 1.0, 100)):
        value = data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < top:
            raise DepthnavError(f"{where}: {key} must be a positive number of metres below {top}; got {value!r}")
        size.append(float(value))
    return (x0, x1, y0, y1), size[0], size[1]


def _walls(data: dict[str, Any], bounds: tuple[float, float, float, float], thickness: float, height: float,
           where: str) -> np.ndarray:
    """The boundary walls, then the interior ones."""
    walls = [boundary_walls(bounds, thickness, height)]
    for i, spec in enumerate(_list(data, "walls", where)):
        if isinstance(spec, dict) and set(spec) == {"solids"}:
            walls.append(_raw_solids(spec["solids"], f"{where}: wall {i}"))
            continue
        if not isinstance(spec, dict):
            raise DepthnavError(f"{where}: wall {i} must be a mapping like {{x0: 0, y0: 0, x1: 4, y1: 0}}")
        walls.append(objects.from_spec({"kind": "wall", "thickness": thickness, "height": height, **spec},
                                       f"{where}: wall {i}"))
    return np.concatenate(walls)


def _robot_grid(solids: np.ndarray, bounds: tuple[float, float, float, float], robot: RobotConfig,
                resolution: float) -> OccupancyGrid:
    """Where the robot's centre may stand among ``solids``: inflated by its checked radius, in its
    height band."""
    return OccupancyGrid.from_solids(solids, bounds, resolution, checked_radius(robot),
                                     (robot.floor_tolerance, robot.height))


def _episode(spec: Any, world: FileWorld, robot: RobotConfig, resolution: float, where: str,
             shared: Callable[[], OccupancyGrid], goal_tolerance: float) -> FileEpisode:
    """One episode, its start and goal free and connected on its own world (``shared``: the grid
    of the file's own objects, built once for every episode that has no objects of its own)."""
    if not isinstance(spec, dict) or not {"start", "goal"} <= set(spec) or set(spec) - set(EPISODE_KEYS):
        raise DepthnavError(f"{where} must be {{start: [x, y, heading], goal: [x, y]}} (optionally with objects "
                            "and key)")
    episode = FileEpisode(_numbers(spec["start"], 3, f"{where} start"),  # type: ignore[arg-type]
                          _numbers(spec["goal"], 2, f"{where} goal"))  # type: ignore[arg-type]
    if "objects" in spec:
        if not isinstance(spec["objects"], list):
            raise DepthnavError(f"{where}: objects must be a list")
        episode.objects, episode.kinds = _objects(spec["objects"], world.walls, f"{where}: ", world.bounds)
    if "key" in spec:
        key = _numbers(spec["key"], 2, f"{where} key")
        if any(k < 0 or k != int(k) for k in key):
            raise DepthnavError(f"{where} key must be two non-negative integers; got {spec['key']!r}")
        episode.key = (int(key[0]), int(key[1]))
    x0, x1, y0, y1 = world.bounds
    grid = (shared() if episode.objects is None
            else _robot_grid(with_walls(episode.objects, world.walls), world.bounds, robot, resolution))
    for label, (px, py) in (("start", episode.start[:2]), ("goal", episode.goal)):
        if not (x0 <= px <= x1 and y0 <= py <= y1):
            raise DepthnavError(f"{where} {label} ({px}, {py}) lies outside the bounds")
        if not grid.is_free((px, py)):
            raise DepthnavError(f"{where} {label} ({px}, {py}) is inside or too close to an obstacle for the robot "
                                f"({checked_radius(robot):.3f} m radius)")
    start, goal = episode.start, episode.goal
    apart = float(np.hypot(goal[0] - start[0], goal[1] - start[1]))
    if apart <= goal_tolerance:
        raise DepthnavError(f"{where}: the goal ({goal[0]:g}, {goal[1]:g}) is {apart:g} m from the start, within the "
                            f"goal tolerance ({goal_tolerance:g} m): the episode would succeed at once; move the goal")
    if shortest_path(grid, np.array(start[:2]), np.array(goal)) is None:
        raise DepthnavError(f"{where}: the goal ({goal[0]}, {goal[1]}) cannot be reached from the start "
                            f"({start[0]}, {start[1]}) with the walls and objects in place")
    return episode


def load_world_file(path: Path, robot: RobotConfig, resolution: float, goal_tolerance: float = 0.0) -> FileWorld:
    """Read and check the world file ``path`` for ``robot`` (its checked radius decides what
    overlaps and what is reachable); every episode's goal must lie farther than
    ``goal_tolerance`` metres from its start.

    Raises:
        DepthnavError: one line naming the file and the item at fault.
    """
    where = str(path)
    if path.is_dir():
        raise DepthnavError(f"--world {path} is a directory; give a YAML world file or one of forest, "
                            "sector_sparse, sector_dense")
    data = read_yaml(path, "world file")
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise DepthnavError(f"{where}: unknown key {unknown[0]!r}; a world file has {', '.join(TOP_KEYS)}")
    if not isinstance(data.get("direct", False), bool):
        raise DepthnavError(f"{where}: direct must be true or false")
    bounds, thickness, height = _floor(data, where)
    walls = _walls(data, bounds, thickness, height, where)
    objs, kinds = _objects(_list(data, "objects", where), walls, f"{where}: ", bounds)
    world = FileWorld(str(data.get("name") or path.stem), bounds, walls, objs, kinds,
                      direct=bool(data.get("direct", False)), wall_size=(thickness, height))
    raw = _list(data, "episodes", where)
    if not raw:
        raise DepthnavError(f"{where}: give at least one episode, e.g. episodes: [{{start: [1, 1, 0], goal: [9, 7]}}]")
    shared = functools.cache(lambda: _robot_grid(world.solids, bounds, robot, resolution))
    world.episodes = [_episode(spec, world, robot, resolution, f"{where}: episode {i}", shared, goal_tolerance)
                      for i, spec in enumerate(raw)]
    return world


def _rows(solids: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.asarray(solids, dtype=float).reshape(-1, 8)]


def _object_specs(world: World) -> list[dict[str, Any]]:
    return [{"kind": kind, "solids": _rows(obj)} for kind, obj in zip(world.kinds, world.objects)]


def episodes_yaml(worlds: list[World], keys: list[tuple[int, int]], name: str) -> str:
    """The world file of ``worlds`` (one run's episodes: the same floor and walls), each with the
    (barrel count, scene) ``keys`` of its random streams, as text. Every number is written so
    that it reads back to the same float; objects are written by their exact solids, once for
    the file when every episode has the same, else with each episode."""
    first = worlds[0]
    x0, x1, y0, y1 = (float(v) for v in first.bounds)
    thickness, height = (float(v) for v in first.wall_size)
    boundary = boundary_walls(first.bounds, thickness, height)
    for w in worlds:
        assert np.array_equal(w.walls[:4], boundary) and np.array_equal(w.walls, first.walls), \
            "one run's worlds share their floor and walls"
    shared = all(len(w.objects) == len(first.objects) and all(np.array_equal(a, b) for a, b in
                                                             zip(w.objects, first.objects)) for w in worlds)
    data: dict[str, Any] = {"name": name, "bounds": {"x": [x0, x1], "y": [y0, y1]}, "wall_thickness": thickness,
                            "wall_height": height, "direct": bool(first.direct),
                            "walls": [{"solids": _rows(first.walls[4:])}] if len(first.walls) > 4 else [],
                            "objects": _object_specs(first) if shared else [], "episodes": []}
    for world, key in zip(worlds, keys):
        entry: dict[str, Any] = {"start": [float(v) for v in world.start], "goal": [float(v) for v in world.goal],
                                 "key": [int(key[0]), int(key[1])]}
        if not shared:
            entry["objects"] = _object_specs(world)
        data["episodes"].append(entry)
    header = ("# The worlds a depthnav navigate run drove, in the world-file format: replay them with\n"
              "# depthnav navigate --world THIS_FILE (with the run's models, planners and settings).\n")
    return header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=120)
