"""World files: a user's own world in YAML, checked before any episode runs.

```yaml
name: my_lab                     # optional
bounds: {x: [0, 10], y: [0, 8]}  # metres: the floor; walls are built around it
wall_thickness: 0.1              # optional, metres
wall_height: 1.0                 # optional, metres
walls:                           # interior walls: part of the map the robot knows
  - {x0: 5, y0: 0, x1: 5, y1: 3.5}
objects:                         # unknown to the robot: it sees them with its camera
  - {kind: box, x: 2, y: 2, length: 0.6, width: 0.4, height: 0.8, yaw: 0.3}
  - {kind: table, x: 7, y: 6, length: 1.2, width: 0.7, height: 0.42}
episodes:                        # start (x, y, heading) and goal (x, y), metres and radians
  - {start: [1, 1, 0], goal: [9, 7]}
```

Object kinds and their keys are those of :func:`depthnav.objects.from_spec`. Refused with one
line naming the item: unknown keys, bad numbers, objects that overlap each other or a wall, a
start or goal outside the floor or inside an obstacle, a goal the start cannot reach.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from depthnav import objects
from depthnav.collision import checked_radius
from depthnav.config import RobotConfig, read_yaml
from depthnav.errors import DepthnavError
from depthnav.navigate.grid import OccupancyGrid
from depthnav.navigate.routing.astar import shortest_path
from depthnav.navigate.geometry import Layout, boundary_walls

TOP_KEYS = ("name", "bounds", "wall_thickness", "wall_height", "walls", "objects", "episodes")


@dataclass
class FileWorld(Layout):
    """A world file's contents, checked: its layout and episodes."""

    episodes: list[tuple[tuple[float, float, float], tuple[float, float]]] = field(default_factory=list)
    """Each episode's start (x, y, heading) and goal (x, y), metres and radians."""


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


def load_world_file(path: Path, robot: RobotConfig, resolution: float) -> FileWorld:
    """Read and check the world file ``path`` for ``robot`` (its checked radius decides what
    overlaps and what is reachable).

    Raises:
        DepthnavError: one line naming the file and the item at fault.
    """
    where = str(path)
    if path.is_dir():
        raise DepthnavError(f"--world {path} is a directory; give a YAML world file or one of forest, "
                            "sector_sparse, sector_dense")
    data = read_yaml(path)
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise DepthnavError(f"{where}: unknown key {unknown[0]!r}; a world file has {', '.join(TOP_KEYS)}")
    b = data.get("bounds")
    if not isinstance(b, dict) or set(b) != {"x", "y"}:
        raise DepthnavError(f"{where}: bounds must be {{x: [x_min, x_max], y: [y_min, y_max]}} in metres")
    x0, x1 = _numbers(b["x"], 2, f"{where}: bounds.x")
    y0, y1 = _numbers(b["y"], 2, f"{where}: bounds.y")
    if not (x0 < x1 and y0 < y1) or max(x1 - x0, y1 - y0) > 200:
        raise DepthnavError(f"{where}: bounds must have x_min < x_max and y_min < y_max, at most 200 m wide")
    bounds = (x0, x1, y0, y1)
    thickness = float(data.get("wall_thickness", 0.1))
    height = float(data.get("wall_height", 1.0))
    if not (0 < thickness < 10 and 0 < height < 100):
        raise DepthnavError(f"{where}: wall_thickness and wall_height must be positive metres")
    walls = [boundary_walls(bounds, thickness, height)]
    for i, spec in enumerate(_list(data, "walls", where)):
        if not isinstance(spec, dict):
            raise DepthnavError(f"{where}: wall {i} must be a mapping like {{x0: 0, y0: 0, x1: 4, y1: 0}}")
        walls.append(objects.from_spec({"kind": "wall", "thickness": thickness, "height": height, **spec},
                                       f"{where}: wall {i}"))
    solids_walls = np.concatenate(walls)
    objs, kinds = [], []
    for i, spec in enumerate(_list(data, "objects", where)):
        if not isinstance(spec, dict):
            raise DepthnavError(f"{where}: object {i} must be a mapping with a kind, e.g. {{kind: box, x: 1, ...}}")
        obj = objects.from_spec(spec, f"{where}: object {i}")
        for j, other in enumerate(objs):
            if objects.footprints_overlap(obj, other):
                raise DepthnavError(f"{where}: objects {j} ({kinds[j]}) and {i} ({spec.get('kind')}) overlap; "
                                    "move one of them")
        if objects.footprints_overlap(obj, solids_walls):
            raise DepthnavError(f"{where}: object {i} ({spec.get('kind')}) overlaps a wall; move it")
        objs.append(obj)
        kinds.append(str(spec.get("kind")))
    world = FileWorld(str(data.get("name") or path.stem), bounds, solids_walls, objs, kinds)
    raw = _list(data, "episodes", where)
    if not raw:
        raise DepthnavError(f"{where}: give at least one episode, e.g. episodes: [{{start: [1, 1, 0], goal: [9, 7]}}]")
    grid = OccupancyGrid.from_solids(world.solids, bounds, resolution, checked_radius(robot),
                                     (robot.floor_tolerance, robot.height))
    for i, spec in enumerate(raw):
        if not isinstance(spec, dict) or set(spec) != {"start", "goal"}:
            raise DepthnavError(f"{where}: episode {i} must be {{start: [x, y, heading], goal: [x, y]}}")
        start = _numbers(spec["start"], 3, f"{where}: episode {i} start")
        goal = _numbers(spec["goal"], 2, f"{where}: episode {i} goal")
        for label, (px, py) in (("start", start[:2]), ("goal", goal)):
            if not (x0 <= px <= x1 and y0 <= py <= y1):
                raise DepthnavError(f"{where}: episode {i} {label} ({px}, {py}) lies outside the bounds")
            if not grid.is_free((px, py)):
                raise DepthnavError(f"{where}: episode {i} {label} ({px}, {py}) is inside or too close to an "
                                    f"obstacle for the robot ({checked_radius(robot):.3f} m radius)")
        if shortest_path(grid, np.array(start[:2]), np.array(goal)) is None:
            raise DepthnavError(f"{where}: episode {i}: the goal ({goal[0]}, {goal[1]}) cannot be reached from the "
                                f"start ({start[0]}, {start[1]}) with the walls and objects in place")
        world.episodes.append((start, goal))  # type: ignore[arg-type]
    return world
