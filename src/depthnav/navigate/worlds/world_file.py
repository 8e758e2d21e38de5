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
as ``episodes.yaml`` does. Refused with one line ``FILE:LINE: ...`` naming the key or item at
fault and its line (:mod:`.file_items` checks the pieces): unknown keys (with a did-you-mean),
values of the wrong type, not finite, out of range or in the wrong unit (a heading or yaw beyond
2 pi is taken for degrees), objects or walls outside the bounds, objects that overlap each other
or a wall, a start or goal outside the floor or inside an obstacle, a goal within the goal
tolerance of its start, a goal the start cannot reach.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

from depthnav import objects
from depthnav.collision import checked_radius
from depthnav.config import RobotConfig, read_yaml
from depthnav.config.loader import did_you_mean, dotted
from depthnav.errors import DepthnavError
from depthnav.navigate.geometry import Layout, World, boundary_walls, with_walls
from depthnav.navigate.grid import OccupancyGrid
from depthnav.navigate.routing.astar import shortest_path
from depthnav.navigate.worlds.file_items import (Source, as_list, built, heading, numbers_list, object_spec, raw_solids,
                                                 real)

TOP_KEYS = ("name", "bounds", "wall_thickness", "wall_height", "direct", "walls", "objects", "episodes")
EPISODE_KEYS = ("start", "goal", "objects", "key")
MAX_WIDTH = 200.0
"""The widest world, metres."""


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


def _objects(src: Source, keys: tuple[Any, ...], specs: Any, walls: np.ndarray,
             bounds: tuple[float, float, float, float]) -> tuple[list[np.ndarray], list[str]]:
    """The objects ``specs`` at ``keys``: inside ``bounds`` (x0, x1, y0, y1 metres), overlapping
    neither each other nor a wall."""
    objs: list[np.ndarray] = []
    kinds: list[str] = []
    x0, x1, y0, y1 = bounds
    for i, spec in enumerate(as_list(src, keys, specs)):
        at = keys + (i,)
        obj, kind = object_spec(src, at, spec)
        xy = np.asarray(obj, dtype=float).reshape(-1, 8)[:, 1:3]
        if not ((xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)).all():
            raise src.at(at, f"{dotted(at)} ({kind}) at ({xy[0, 0]:g}, {xy[0, 1]:g}) lies outside the world's bounds "
                             f"(x {x0:g} to {x1:g}, y {y0:g} to {y1:g} m); move it inside or widen bounds")
        for j, other in enumerate(objs):
            if objects.footprints_overlap(obj, other):
                raise src.at(at, f"{dotted(keys)} {j} ({kinds[j]}) and {i} ({kind}) overlap; move one of them")
        if objects.footprints_overlap(obj, walls):
            raise src.at(at, f"{dotted(at)} ({kind}) overlaps a wall; move it")
        objs.append(obj)
        kinds.append(kind)
    return objs, kinds


def _floor(src: Source) -> tuple[tuple[float, float, float, float], float, float]:
    """(bounds, wall thickness, wall height) of a world file, checked."""
    data, shape = src.data, "{x: [x_min, x_max], y: [y_min, y_max]} in metres"
    if "bounds" not in data:
        raise src.at(("bounds",), f"bounds is missing; give bounds: {shape}")
    b = data["bounds"]
    if not isinstance(b, dict):
        raise src.bad(("bounds",), f"must be {shape}; got {b!r}")
    for key in b:
        if key not in ("x", "y"):
            raise src.at(("bounds", key), f"unknown key {key!r} in bounds{did_you_mean(key, 'xy')}; bounds is {shape}")
    extent = []
    for axis in ("x", "y"):
        if axis not in b:
            raise src.bad(("bounds",), f"needs {axis}: bounds is {shape}")
        low, high = numbers_list(src, ("bounds", axis), b[axis], 2, f"[{axis}_min, {axis}_max] in metres")
        if not low < high or high - low > MAX_WIDTH:
            raise src.bad(("bounds", axis), f"[{low:g}, {high:g}] must have {axis}_min < {axis}_max and span at "
                                            f"most {MAX_WIDTH:g} m")
        extent += [low, high]
    size = []
    for key, default, top in (("wall_thickness", 0.1, 10), ("wall_height", 1.0, 100)):
        value = data.get(key, default)
        if not (real(value) and 0 < value < top):
            raise src.bad((key,), f"must be a positive number of metres below {top}; got {value!r}")
        size.append(float(value))
    return (extent[0], extent[1], extent[2], extent[3]), size[0], size[1]


def _walls(src: Source, bounds: tuple[float, float, float, float], thickness: float, height: float) -> np.ndarray:
    """The boundary walls, then the interior ones (whose ends lie inside ``bounds``)."""
    walls = [boundary_walls(bounds, thickness, height)]
    x0, x1, y0, y1 = bounds
    for i, spec in enumerate(as_list(src, ("walls",), src.data.get("walls"))):
        at = ("walls", i)
        if isinstance(spec, dict) and "solids" in spec:
            odd = [key for key in spec if key != "solids"]
            if odd:
                raise src.at(at + (odd[0],), f"{dotted(at)}: a wall given by its solids is {{solids: [[...], ...]}} "
                                             f"alone; drop {odd[0]}")
            walls.append(raw_solids(src, at + ("solids",), spec["solids"]))
            continue
        if not isinstance(spec, dict):
            raise src.bad(at, f"must be a mapping like {{x0: 0, y0: 0, x1: 4, y1: 0}} (metres); got {spec!r}")
        if spec.get("kind", "wall") != "wall":
            raise src.bad(at + ("kind",), f"must be wall (or left out); got {spec['kind']!r}: other kinds go in "
                                          "objects")
        spec = {key: value for key, value in spec.items() if key != "kind"}
        walls.append(built(src, at, spec, "wall", {"thickness": thickness, "height": height}))
        for xk, yk in (("x0", "y0"), ("x1", "y1")):
            px, py = spec[xk], spec[yk]
            if not (x0 <= px <= x1 and y0 <= py <= y1):
                raise src.at(at + (xk if not x0 <= px <= x1 else yk,),
                             f"{dotted(at)} end ({px:g}, {py:g}) lies outside the world's bounds (x {x0:g} to "
                             f"{x1:g}, y {y0:g} to {y1:g} m); move it inside or widen bounds")
    return np.concatenate(walls)


def _robot_grid(solids: np.ndarray, bounds: tuple[float, float, float, float], robot: RobotConfig,
                resolution: float) -> OccupancyGrid:
    """Where the robot's centre may stand among ``solids``: inflated by its checked radius, in its
    height band."""
    return OccupancyGrid.from_solids(solids, bounds, resolution, checked_radius(robot),
                                     (robot.floor_tolerance, robot.height))


def _episode_keys(src: Source, i: int, spec: Any) -> FileEpisode:
    """Episode ``i``'s keys, each checked for its type and unit (not yet against the world)."""
    at, shape = ("episodes", i), "{start: [x, y, heading], goal: [x, y]} (optionally with objects and key)"
    if not isinstance(spec, dict):
        raise src.bad(at, f"must be {shape}; got {spec!r}")
    for key in spec:
        if key not in EPISODE_KEYS:
            raise src.at(at + (key,), f"unknown key {key!r} in {dotted(at)}{did_you_mean(key, EPISODE_KEYS)}; an "
                                      f"episode is {shape}")
    for key in ("start", "goal"):
        if key not in spec:
            raise src.bad(at, f"needs {key}: an episode is {shape}")
    start = numbers_list(src, at + ("start",), spec["start"], 3, "[x, y, heading] (metres, radians)")
    heading(src, at + ("start",), start[2], "heading")
    goal = numbers_list(src, at + ("goal",), spec["goal"], 2, "[x, y] in metres")
    episode = FileEpisode(start, goal)  # type: ignore[arg-type]
    if "key" in spec:
        key = spec["key"]
        if not (isinstance(key, list) and len(key) == 2 and all(real(k) and k >= 0 and k == int(k) for k in key)):
            raise src.bad(at + ("key",), f"must be two non-negative integers [barrel count, scene]; got {key!r}")
        episode.key = (int(key[0]), int(key[1]))
    return episode


def _nearest(world: FileWorld, episode: FileEpisode, at: tuple[Any, ...], point: tuple[float, float]) -> str:
    """The object of the episode's world nearest ``point`` (or a wall), as the file names it."""
    own = episode.objects is not None
    objs, kinds = (episode.objects, episode.kinds) if own else (world.objects, world.kinds)
    base = at + ("objects",) if own else ("objects",)
    xy = np.array(point, dtype=float)
    near = [(float(objects.footprint_distance(obj, xy).min()), f"{dotted(base + (i,))} ({kind})")
            for i, (obj, kind) in enumerate(zip(objs or [], kinds or []))]
    return min(near + [(float(objects.footprint_distance(world.walls, xy).min()), "a wall")])[1]


def _episode(src: Source, i: int, world: FileWorld, robot: RobotConfig, resolution: float,
             shared: Callable[[], OccupancyGrid], goal_tolerance: float) -> FileEpisode:
    """Episode ``i``, its start and goal free and connected on its own world (``shared``: the grid
    of the file's own objects, built once for every episode that has no objects of its own)."""
    at = ("episodes", i)
    spec = src.data["episodes"][i]
    episode = _episode_keys(src, i, spec)
    if "objects" in spec:
        episode.objects, episode.kinds = _objects(src, at + ("objects",), spec["objects"], world.walls, world.bounds)
    x0, x1, y0, y1 = world.bounds
    grid = (shared() if episode.objects is None
            else _robot_grid(with_walls(episode.objects, world.walls), world.bounds, robot, resolution))
    for label, (px, py) in (("start", episode.start[:2]), ("goal", episode.goal)):
        if not (x0 <= px <= x1 and y0 <= py <= y1):
            raise src.at(at + (label,), f"{dotted(at + (label,))} ({px:g}, {py:g}) lies outside the bounds (x {x0:g} "
                                        f"to {x1:g}, y {y0:g} to {y1:g} m); move it inside")
        if not grid.is_free((px, py)):
            near = _nearest(world, episode, at, (px, py))
            raise src.at(at + (label,), f"{dotted(at + (label,))} ({px}, {py}) is inside or too close to an obstacle "
                                        f"({near}) for the robot ({checked_radius(robot):.3f} m radius); move one of "
                                        "them")
    start, goal = episode.start, episode.goal
    apart = float(np.hypot(goal[0] - start[0], goal[1] - start[1]))
    if apart <= goal_tolerance:
        raise src.at(at + ("goal",), f"episode {i}: the goal ({goal[0]:g}, {goal[1]:g}) is {apart:g} m from the "
                                     f"start, within the goal tolerance ({goal_tolerance:g} m): the episode would "
                                     "succeed at once; move the goal")
    if shortest_path(grid, np.array(start[:2]), np.array(goal)) is None:
        raise src.at(at + ("goal",), f"episode {i}: the goal ({goal[0]}, {goal[1]}) cannot be reached from the start "
                                     f"({start[0]}, {start[1]}) with the walls and objects in place")
    return episode


def _top(src: Source) -> None:
    """The file's own keys: known ones, a text name and a true/false direct."""
    for key in src.data:
        if key not in TOP_KEYS:
            raise src.at((key,), f"unknown key {key!r} in the world file{did_you_mean(key, TOP_KEYS)}; a world file "
                                 f"has {', '.join(TOP_KEYS)}")
    name = src.data.get("name")
    if name is not None and not isinstance(name, str):
        raise src.bad(("name",), f"must be text, e.g. name: my_lab; got {name!r}")
    if not isinstance(src.data.get("direct", False), bool):
        raise src.bad(("direct",), f"must be true or false; got {src.data['direct']!r}")


def load_world_file(path: Path, robot: RobotConfig, resolution: float, goal_tolerance: float = 0.0) -> FileWorld:
    """Read and check the world file ``path`` for ``robot`` (its checked radius decides what
    overlaps and what is reachable); every episode's goal must lie farther than
    ``goal_tolerance`` metres from its start.

    Raises:
        DepthnavError: one line ``FILE:LINE: ...`` naming the key or item at fault and its line.
    """
    if path.is_dir():
        raise DepthnavError(f"--world {path} is a directory; give a YAML world file or one of forest, "
                            "sector_sparse, sector_dense")
    src = Source(path, read_yaml(path, "world file"))
    _top(src)
    bounds, thickness, height = _floor(src)
    walls = _walls(src, bounds, thickness, height)
    objs, kinds = _objects(src, ("objects",), src.data.get("objects"), walls, bounds)
    world = FileWorld(str(src.data.get("name") or path.stem), bounds, walls, objs, kinds,
                      direct=bool(src.data.get("direct", False)), wall_size=(thickness, height))
    if not as_list(src, ("episodes",), src.data.get("episodes")):
        raise src.at(("episodes",), "episodes is missing or empty; give at least one, e.g. episodes: "
                                    "[{start: [1, 1, 0], goal: [9, 7]}]")
    shared = functools.cache(lambda: _robot_grid(world.solids, bounds, robot, resolution))
    world.episodes = [_episode(src, i, world, robot, resolution, shared, goal_tolerance)
                      for i in range(len(src.data["episodes"]))]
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
