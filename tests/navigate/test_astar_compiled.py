"""The compiled global planner (numba kernels) against its pure-Python reference: the same cells in
the same order and the same pulled way points on random grids and on the Sector Worlds; its paths
against SciPy's Dijkstra; numba's on-disk cache; and its speed."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from depthnav.collision import checked_radius
from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.navigate.grid import OccupancyGrid
from depthnav.navigate.routing import kernels
from depthnav.navigate.routing.astar import (_astar_reference, _shortest_path_reference, _string_pull_reference,
                                             shortest_path)
from depthnav.navigate.worlds.sector import build_layout

ROBOT = GenerateConfig().robot
BAND = (ROBOT.floor_tolerance, ROBOT.height)


def obstacle_field(rng: np.random.Generator, shape: tuple[int, int], density: float) -> np.ndarray:
    """(nx, ny) bool: random blobs (single cells and small squares) covering about ``density``."""
    occupied = rng.random(shape) < density / 3
    for i, j in np.argwhere(rng.random(shape) < density / 20):
        k = int(rng.integers(2, 5))
        occupied[i:i + k, j:j + k] = True
    return occupied


def walls_with_doors(rng: np.random.Generator, shape: tuple[int, int], closed: bool) -> np.ndarray:
    """(nx, ny) bool: walls across x at random columns, each with a door (the last one shut when
    ``closed``), over a sparse obstacle field."""
    occupied = obstacle_field(rng, shape, 0.05)
    columns = np.sort(rng.choice(np.arange(3, shape[0] - 3), size=3, replace=False))
    for k, i in enumerate(columns):
        occupied[i, :] = True
        if not (closed and k == len(columns) - 1):
            j = int(rng.integers(0, shape[1] - 3))
            occupied[i, j:j + int(rng.integers(1, 4))] = False
    return occupied


def compiled_cells(occupied: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> list | None:
    cells = kernels.astar_cells(np.ascontiguousarray(occupied), *start, *goal)
    return [tuple(c) for c in cells.tolist()] if len(cells) else None


def random_cases(seed: int, count: int) -> list[tuple[np.ndarray, tuple[int, int], tuple[int, int]]]:
    """(occupied, start cell, goal cell): obstacle fields and walls with doors, open and shut, of
    random shapes; ends drawn among the free cells, sometimes equal, sometimes on an occupied cell."""
    rng = np.random.default_rng(seed)
    cases = []
    for k in range(count):
        shape = (int(rng.integers(12, 70)), int(rng.integers(8, 70)))
        occupied = (obstacle_field(rng, shape, float(rng.uniform(0.05, 0.5))) if k % 3 == 0
                    else walls_with_doors(rng, shape, closed=k % 3 == 2))
        free, solid = np.argwhere(~occupied), np.argwhere(occupied)
        start, goal = (tuple(int(v) for v in free[rng.integers(len(free))]) for _ in range(2))
        if k % 10 == 1:
            goal = start
        elif k % 10 == 4 and len(solid):
            goal = tuple(int(v) for v in solid[rng.integers(len(solid))])
        elif k % 10 == 7 and len(solid):
            start = tuple(int(v) for v in solid[rng.integers(len(solid))])
        cases.append((occupied, start, goal))
    return cases


def test_compiled_astar_returns_the_reference_cells_on_random_grids():
    outcomes = {"path": 0, "none": 0, "one cell": 0}
    for occupied, start, goal in random_cases(0, 300):
        expected = _astar_reference(occupied, start, goal)
        assert compiled_cells(occupied, start, goal) == expected, (occupied.shape, start, goal)
        outcomes["none" if expected is None else "one cell" if len(expected) == 1 else "path"] += 1
    assert min(outcomes.values()) >= 10  # every kind of outcome was exercised


def test_compiled_planner_keeps_the_reference_way_points_on_random_grids():
    rng = np.random.default_rng(1)
    planned = 0
    for occupied, _, _ in random_cases(2, 120):
        resolution = float(rng.choice([0.05, 0.1, 0.37]))
        grid = OccupancyGrid((float(rng.uniform(-3, 3)), float(rng.uniform(-3, 3))), resolution, occupied)
        extent = np.array(occupied.shape) * resolution
        for _ in range(3):
            start, goal = (np.asarray(grid.origin) + rng.uniform(-0.05, 1.05, 2) * extent for _ in range(2))
            expected = _shortest_path_reference(grid, start, goal)
            path = shortest_path(grid, start, goal)
            assert (path is None) == (expected is None)
            if expected is not None:
                planned += 1
                assert np.array_equal(path, expected)
    assert planned >= 50


def test_compiled_string_pulling_keeps_the_reference_points_of_any_polyline():
    rng = np.random.default_rng(3)
    for occupied, _, _ in random_cases(4, 60):
        grid = OccupancyGrid((-1.0, 0.5), 0.05, occupied)
        extent = np.array(occupied.shape) * grid.resolution
        walk = np.cumsum(rng.normal(0.0, 0.08, (int(rng.integers(1, 200)), 2)), axis=0)
        points = np.asarray(grid.origin) + extent * rng.uniform(0.2, 0.8, 2) + walk  # may leave the grid
        kept = kernels.string_pull(np.ascontiguousarray(occupied), -1.0, 0.5, 0.05, points)
        assert np.array_equal(points[kept], _string_pull_reference(grid, points))


@pytest.mark.parametrize("name", ["sector_sparse", "sector_dense"])
def test_compiled_planner_matches_the_reference_on_the_sector_worlds(name):
    layout = build_layout(name, NavigateConfig().sector, ROBOT, 0.05)
    rng = np.random.default_rng(5)
    for solids, inflation in ((layout.solids, checked_radius(ROBOT)), (layout.walls, checked_radius(ROBOT) + 0.2)):
        grid = OccupancyGrid.from_solids(solids, layout.bounds, 0.05, inflation, BAND)
        free = np.argwhere(~grid.occupied)
        ends = [(layout.centres[0], layout.centres[-1]), (layout.centres[2], layout.centres[6])]
        ends += [tuple(np.asarray(grid.origin) + (free[rng.integers(len(free))] + rng.random(2)) * 0.05
                       for _ in range(2)) for _ in range(4)]
        for start, goal in ends:
            expected = _shortest_path_reference(grid, start, goal)
            assert expected is not None and len(expected) >= 2
            assert np.array_equal(shortest_path(grid, start, goal), expected)


def dijkstra_cost(occupied: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """The 8-connected shortest path cost, cells, by SciPy (no diagonal past an occupied cell)."""
    csgraph = pytest.importorskip("scipy.sparse.csgraph")
    sparse = pytest.importorskip("scipy.sparse")
    nx, ny = occupied.shape
    index = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, weights = [], [], []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
        ok = (i + di < nx) & (j + dj >= 0) & (j + dj < ny)
        i, j = i[ok], j[ok]
        ok = ~occupied[i, j] & ~occupied[i + di, j + dj]
        if di and dj:
            ok &= ~occupied[i + di, j] & ~occupied[i, j + dj]
        rows.append(index[i[ok], j[ok]])
        cols.append(index[i[ok] + di, j[ok] + dj])
        weights.append(np.full(ok.sum(), math.hypot(di, dj)))
    rows, cols, weights = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    graph = sparse.coo_matrix((weights, (rows, cols)), shape=(nx * ny, nx * ny)).tocsr()
    return float(csgraph.dijkstra(graph, directed=False, indices=index[start])[index[goal]])


def test_compiled_paths_are_valid_and_as_short_as_scipys_dijkstra():
    for occupied, start, goal in random_cases(6, 80):
        if occupied[start] or occupied[goal]:
            continue
        cells = compiled_cells(occupied, start, goal)
        best = dijkstra_cost(occupied, start, goal)
        if cells is None:
            assert best == math.inf
            continue
        steps = np.diff(np.array(cells), axis=0)
        assert cells[0] == start and cells[-1] == goal and not any(occupied[c] for c in cells)
        assert np.all(np.abs(steps).max(axis=1) == 1)
        for (i, j), (di, dj) in zip(cells, steps):
            assert not (di and dj and (occupied[i + di, j] or occupied[i, j + dj]))  # no corner cut
        assert math.isclose(float(np.hypot(steps[:, 0], steps[:, 1]).sum()), best, rel_tol=1e-12)


def test_a_fresh_process_loads_the_kernels_from_numbas_cache():
    grid = OccupancyGrid((0.0, 0.0), 0.05, np.zeros((20, 20), bool))
    assert shortest_path(grid, np.array([0.1, 0.1]), np.array([0.9, 0.6])) is not None  # compiled, cached
    code = ("import numpy as np; from depthnav.navigate.grid import OccupancyGrid;"
            "from depthnav.navigate.routing import astar, kernels;"
            "g = OccupancyGrid((0.0, 0.0), 0.05, np.zeros((20, 20), bool));"
            "astar.shortest_path(g, np.array([0.1, 0.1]), np.array([0.9, 0.6]));"
            "s = [k.stats for k in (kernels.astar_cells, kernels.string_pull)];"
            "print(sum(sum(x.cache_hits.values()) for x in s), sum(sum(x.cache_misses.values()) for x in s))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["2", "0"]
