"""The Sector Worlds: the paper's second experiment, with objects never seen in training.

The paper publishes neither the worlds' sizes nor their objects; depthnav's are these, built from
code and seeded. A grid of ``sectors_x`` x ``sectors_y`` square sectors (``sector_size`` metres)
walled in; each wall between two neighbouring sectors has one door (``door_width``) at a random
place along it. Objects of the world's kinds stand inside the sectors, never within
``centre_clearance`` of a sector's centre (where episodes start and end), within
``door_clearance`` of a door, or within ``object_spacing`` of another object or a wall. The
layout is static (it depends on ``world_seed`` only); every sector centre reaches every other
with the objects in place (a layout that would cut one off is drawn again). Episode ``p`` goes
from the centre of one sector to the centre of another, both drawn from (seed, p).

- ``sector_sparse`` (world A): ``sparse_objects`` per sector of ``sparse_kinds``;
- ``sector_dense`` (world B): ``dense_objects`` per sector of ``dense_kinds`` (more kinds).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from depthnav import objects
from depthnav.collision import checked_radius
from depthnav.config import RobotConfig, SectorConfig
from depthnav import rng as streams
from depthnav.errors import DepthnavError
from depthnav.navigate.grid import OccupancyGrid
from depthnav.navigate.geometry import Layout, boundary_walls

LAYOUT_ATTEMPTS = 20
"""Layouts drawn before giving up on one whose sector centres all reach each other."""
PLACEMENT_ATTEMPTS = 200
"""Draws per object before it is left out."""
SIZE_ORDER = ("table", "box", "wall", "low", "cylinder", "can", "pole")
"""Object kinds from the largest footprint to the smallest."""


@dataclass
class SectorLayout(Layout):
    """The static part of a Sector World: its layout, sector centres and doors."""

    centres: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(S, 2) sector centres, metres."""
    doors: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(D, 2) door centres, metres."""


def _interior_walls(cfg: SectorConfig, rng: np.random.Generator) -> tuple[list[np.ndarray], list[tuple[float, float]]]:
    """Walls between neighbouring sectors, one door in each; returns the wall solids and door centres."""
    s, t, dw, h = cfg.sector_size, cfg.wall_thickness, cfg.door_width, cfg.wall_height
    walls: list[np.ndarray] = []
    doors: list[tuple[float, float]] = []
    margin = max(dw / 2 + t, 0.25 * s)

    def split(a: tuple[float, float], b: tuple[float, float], along_x: bool) -> None:
        lo, hi = (a[0], b[0]) if along_x else (a[1], b[1])
        c = rng.uniform(lo + margin, hi - margin) if hi - lo > 2 * margin else (lo + hi) / 2
        fixed = a[1] if along_x else a[0]
        for p, q in ((lo - t / 2, c - dw / 2), (c + dw / 2, hi + t / 2)):
            if q - p > 1e-6:
                walls.append(objects.wall(p, fixed, q, fixed, t, h) if along_x else objects.wall(fixed, p, fixed, q, t, h))
        doors.append((c, fixed) if along_x else (fixed, c))

    for i in range(1, cfg.sectors_x):
        for j in range(cfg.sectors_y):
            split((i * s, j * s), (i * s, (j + 1) * s), along_x=False)
    for j in range(1, cfg.sectors_y):
        for i in range(cfg.sectors_x):
            split((i * s, j * s), ((i + 1) * s, j * s), along_x=True)
    return walls, doors


def build_layout(name: str, cfg: SectorConfig, robot: RobotConfig, resolution: float) -> SectorLayout:
    """The static layout of ``sector_sparse`` or ``sector_dense``.

    Raises:
        DepthnavError: when no layout of LAYOUT_ATTEMPTS keeps every sector reachable.
    """
    dense = name == "sector_dense"
    count = cfg.dense_objects if dense else cfg.sparse_objects
    kinds = cfg.dense_kinds if dense else cfg.sparse_kinds
    for kind in kinds:
        if kind not in objects.OBJECT_KINDS or kind == "wall":
            raise DepthnavError(f"sector.{'dense' if dense else 'sparse'}_kinds names {kind!r}; choose from "
                                f"{', '.join(k for k in objects.OBJECT_KINDS if k != 'wall')}")
    s = cfg.sector_size
    bounds = (0.0, cfg.sectors_x * s, 0.0, cfg.sectors_y * s)
    centres = np.array([((i + 0.5) * s, (j + 0.5) * s) for j in range(cfg.sectors_y) for i in range(cfg.sectors_x)])
    for attempt in range(LAYOUT_ATTEMPTS):
        rng = streams.generator(f"sector/layout/{name}", cfg.world_seed, attempt)
        inner, door_list = _interior_walls(cfg, rng)
        walls = np.concatenate([boundary_walls(bounds, cfg.wall_thickness, cfg.wall_height), *inner])
        doors = np.asarray(door_list, dtype=float).reshape(-1, 2)
        wall_circles = [objects.bounding_circle(w[None]) for w in walls]
        placed: list[np.ndarray] = []
        placed_kinds: list[str] = []
        for index, centre in enumerate(centres):
            # The largest kinds are placed first, while there is room for them.
            mine = sorted((kinds[(index * count + m) % len(kinds)] for m in range(count)), key=SIZE_ORDER.index)
            for kind in mine:
                obj = _place(kind, centre, cfg, walls, wall_circles, doors, placed, rng)
                if obj is not None:
                    placed.append(obj)
                    placed_kinds.append(kind)
        layout = SectorLayout(name, bounds, walls, placed, placed_kinds, centres, doors)
        grid = OccupancyGrid.from_solids(layout.solids, bounds, resolution, checked_radius(robot),
                                         (robot.floor_tolerance, robot.height))
        if all_connected(grid, centres):
            return layout
    raise DepthnavError(f"no layout of {name} in {LAYOUT_ATTEMPTS} draws keeps every sector reachable; lower "
                        f"sector.{'dense' if dense else 'sparse'}_objects or widen sector.door_width")


def _place(kind: str, centre: np.ndarray, cfg: SectorConfig, walls: np.ndarray,
           wall_circles: list[tuple[float, float, float]], doors: np.ndarray, placed: list[np.ndarray],
           rng: np.random.Generator) -> np.ndarray | None:
    """One object of ``kind`` in the sector around ``centre``, or None when it does not fit."""
    half = cfg.sector_size / 2 - cfg.wall_thickness / 2
    for _ in range(PLACEMENT_ATTEMPTS):
        x, y = centre + rng.uniform(-half, half, size=2)
        obj = objects.sample_object(kind, float(x), float(y), rng)
        if objects.footprint_distance(obj, centre).min() < cfg.centre_clearance:
            continue
        if len(doors) and objects.footprint_distance(obj, doors).min() < cfg.door_clearance:
            continue
        circle = objects.bounding_circle(obj)
        near = [w for w, c in zip(walls, wall_circles) if objects.circles_within(circle, c, cfg.object_spacing)]
        if near and objects.footprints_overlap(obj, np.stack(near), cfg.object_spacing):
            continue
        if any(objects.circles_within(circle, objects.bounding_circle(other), cfg.object_spacing)
               and objects.footprints_overlap(obj, other, cfg.object_spacing) for other in placed):
            continue
        return obj
    return None


def all_connected(grid: OccupancyGrid, points: np.ndarray) -> bool:
    """Whether every point lies in the free cells reachable from the first (8-connected)."""
    free = ~grid.occupied
    cells = [grid.cell(p) for p in points]
    if not all(free[c] for c in cells):
        return False
    reach = np.zeros_like(free)
    reach[cells[0]] = True
    while True:
        grown = reach.copy()
        grown[1:, :] |= reach[:-1, :]
        grown[:-1, :] |= reach[1:, :]
        grown[:, 1:] |= reach[:, :-1]
        grown[:, :-1] |= reach[:, 1:]
        grown[1:, 1:] |= reach[:-1, :-1]
        grown[:-1, :-1] |= reach[1:, 1:]
        grown[1:, :-1] |= reach[:-1, 1:]
        grown[:-1, 1:] |= reach[1:, :-1]
        grown &= free
        if all(grown[c] for c in cells):
            return True
        if np.array_equal(grown, reach):
            return False
        reach = grown


def sector_pair(n_sectors: int, seed: int, pair: int) -> tuple[int, int]:
    """(start sector, goal sector) of episode ``pair``: two different sectors drawn from (seed, pair)."""
    rng = streams.generator("sector/pair", seed, pair)
    start = int(rng.integers(n_sectors))
    goal = int(rng.integers(n_sectors - 1))
    return start, goal + (goal >= start)
