"""The global planner on hand-made maps: occupancy, A* with string pulling, and the carrot."""

from __future__ import annotations

import itertools
import math

import numpy as np

from depthnav.objects import footprint_distance
from depthnav.navigate.grid import OccupancyGrid
from depthnav.navigate.routing.astar import path_length, shortest_path
from depthnav.navigate.routing.carrot import Carrot

RES = 0.05
INFLATION = 0.25
BAND = (0.03, 0.48)
ROOM = (0.0, 6.0, 0.0, 4.0)
BOUNDS = (-0.5, 6.5, -0.5, 4.5)
WALL = 0.05  # half thickness, metres
DOOR = (2.6, 3.6)  # the interior wall's door, y range, metres
START, GOAL = np.array([1.0, 1.0]), np.array([5.0, 1.0])


def box(x0: float, x1: float, y0: float, y1: float, z: tuple[float, float] = (0.0, 1.0), yaw: float = 0.0) -> list:
    return [1, (x0 + x1) / 2, (y0 + y1) / 2, z[0], z[1], (x1 - x0) / 2, (y1 - y0) / 2, yaw]


def room(door_open: bool = True) -> np.ndarray:
    """A 6 x 4 m room, its interior wall at x = 3 with a door at y in DOOR."""
    x0, x1, y0, y1 = ROOM
    walls = [box(x0 - 2 * WALL, x1 + 2 * WALL, y0 - 2 * WALL, y0), box(x0 - 2 * WALL, x1 + 2 * WALL, y1, y1 + 2 * WALL),
             box(x0 - 2 * WALL, x0, y0, y1), box(x1, x1 + 2 * WALL, y0, y1),
             box(3 - WALL, 3 + WALL, y0, DOOR[0]), box(3 - WALL, 3 + WALL, DOOR[1], y1)]
    if not door_open:
        walls.append(box(3 - WALL, 3 + WALL, DOOR[0], DOOR[1]))
    return np.array(walls, dtype=float)


def grid_of(solids: np.ndarray, bounds: tuple = BOUNDS) -> OccupancyGrid:
    return OccupancyGrid.from_solids(solids, bounds, RES, INFLATION, BAND)


def clearance(points: np.ndarray, solids: np.ndarray) -> np.ndarray:
    return footprint_distance(solids, points).min(axis=-1)


def densify(path: np.ndarray, step: float) -> np.ndarray:
    out = [np.linspace(a, b, math.ceil(np.linalg.norm(b - a) / step) + 1) for a, b in itertools.pairwise(path)]
    return np.concatenate(out)


def around_corner(p: np.ndarray, c: np.ndarray, r: float) -> tuple[float, np.ndarray]:
    """Tangent length from p to the circle (c, r) and the upper tangent point."""
    d = float(np.linalg.norm(p - c))
    phi, alpha = math.atan2(*(p - c)[::-1]), math.acos(r / d)
    touch = [c + r * np.array([math.cos(phi + s * alpha), math.sin(phi + s * alpha)]) for s in (-1, 1)]
    return math.sqrt(d * d - r * r), max(touch, key=lambda q: q[1])


def test_the_shortest_path_goes_through_the_door():
    solids = room()
    grid = grid_of(solids)
    path = shortest_path(grid, START, GOAL)
    assert path is not None
    assert np.array_equal(path[0], START) and np.array_equal(path[-1], GOAL)
    assert all(grid.is_free(p) for p in path)
    dense = densify(path, RES / 4)
    assert clearance(dense, solids).min() >= INFLATION - RES
    crossing = dense[np.argmin(np.abs(dense[:, 0] - 3.0))]
    assert DOOR[0] < crossing[1] < DOOR[1]
    # Analytic: tangent to the inflated lower jamb's corner circles, around them, across the
    # wall's top (2 WALL), and down to the goal (symmetric about x = 3).
    corner = np.array([3 - WALL, DOOR[0]])
    tangent, touch = around_corner(START, corner, INFLATION)
    arc = INFLATION * (math.atan2(touch[1] - corner[1], touch[0] - corner[0]) - math.pi / 2)
    shortest = 2 * (tangent + arc) + 2 * WALL
    assert abs(path_length(path) - shortest) <= 2 * RES
    assert len(path) <= 6


def test_no_path_through_a_closed_door_or_to_a_goal_in_an_obstacle():
    assert shortest_path(grid_of(room(door_open=False)), START, GOAL) is None
    grid = grid_of(room())
    assert shortest_path(grid, START, np.array([3.0, 1.0])) is None  # inside the wall
    assert shortest_path(grid, START, np.array([3.0 + WALL + INFLATION / 2, 1.0])) is None  # in its inflation
    assert shortest_path(grid, np.array([3.0, 1.0]), GOAL) is None
    assert shortest_path(grid, START, np.array([9.0, 1.0])) is None  # off the map


def test_occupancy_of_rotated_boxes_cylinders_and_the_bounds():
    yaw = math.pi / 4
    solids = np.array([box(-0.5, 0.5, -0.1, 0.1, yaw=yaw), [0, 3.0, 0.0, 0.0, 1.0, 0.3, 0.0, 0.0]])
    grid = OccupancyGrid.from_solids(solids, (-2.0, 5.0, -2.0, 2.0), RES, 0.1)
    ij = np.stack(np.meshgrid(np.arange(grid.occupied.shape[0]), np.arange(grid.occupied.shape[1]), indexing="ij"), -1)
    centres = np.asarray(grid.origin) + (ij + 0.5) * RES
    # Rotated box: distance from the centre to its own frame's rectangle.
    c, s = math.cos(yaw), math.sin(yaw)
    u, v = c * centres[..., 0] + s * centres[..., 1], -s * centres[..., 0] + c * centres[..., 1]
    box_gap = np.hypot(np.maximum(np.abs(u) - 0.5, 0), np.maximum(np.abs(v) - 0.1, 0))
    cyl_gap = np.hypot(centres[..., 0] - 3.0, centres[..., 1]) - 0.3
    edge = np.minimum.reduce([centres[..., 0] + 2, 5 - centres[..., 0], centres[..., 1] + 2, 2 - centres[..., 1]])
    expected = (box_gap <= 0.1) | (cyl_gap <= 0.1) | (edge <= 0.1)
    assert np.array_equal(grid.occupied, expected)
    assert grid.cell((-2.0 + 0.5 * RES, -2.0 + 1.5 * RES)) == (0, 1)
    assert np.allclose(grid.centre(0, 1), (-2.0 + 0.5 * RES, -2.0 + 1.5 * RES))
    assert not grid.is_free((0.0, 0.0)) and grid.is_free((1.5, 0.0)) and not grid.is_free((9.0, 0.0))


def test_solids_outside_the_height_band_do_not_block():
    bounds = (0.0, 6.0, 0.0, 4.0)
    low = np.array([box(2.5, 3.5, 0.0, 4.0, z=(0.0, 0.02))])  # a 2 cm strip across the room
    high = np.array([box(2.5, 3.5, 0.0, 4.0, z=(0.5, 1.0))])  # above the robot
    for solids in (low, high, np.concatenate([low, high])):
        path = shortest_path(grid_of(solids, bounds), START, GOAL)
        assert path is not None and len(path) == 2
    tall = np.array([box(2.5, 3.5, 0.0, 3.0, z=(0.0, 0.1))])
    path = shortest_path(grid_of(tall, bounds), START, GOAL)
    assert path is not None and len(path) > 2


def test_string_pulling_in_open_space_keeps_start_and_goal_only():
    grid = OccupancyGrid.from_solids(np.zeros((0, 8)), (0.0, 12.0, 0.0, 12.0), RES, INFLATION, BAND)
    start, goal = np.array([0.53, 0.71]), np.array([11.2, 6.37])
    path = shortest_path(grid, start, goal)
    assert path is not None and path.shape == (2, 2)
    assert np.array_equal(path[0], start) and np.array_equal(path[-1], goal)
    assert math.isclose(path_length(path), float(np.linalg.norm(goal - start)))
    same = shortest_path(grid, start, start + RES / 10)  # start and goal in one cell
    assert same is not None and same.shape == (2, 2)


def test_a_240_cell_grid_builds_and_plans_across_a_cluttered_world():
    """Speed is `make bench`'s business (no timed assertions here): this checks the 12x12 m grid
    at 5 cm and a free path across it."""
    rng = np.random.default_rng(0)
    n = 100
    solids = np.zeros((n, 8))
    solids[:, 0] = rng.integers(0, 2, n)
    solids[:, 1:3] = rng.uniform(1.0, 11.0, (n, 2))
    solids[:, 4] = 1.0
    solids[:, 5:7] = rng.uniform(0.05, 0.2, (n, 2))
    solids[:, 7] = rng.uniform(0.0, math.pi, n)
    walls = np.array([box(3 - WALL, 3 + WALL, 3.0, 12.0), box(6 - WALL, 6 + WALL, 0.0, 9.0),
                      box(9 - WALL, 9 + WALL, 3.0, 12.0)])
    grid = OccupancyGrid.from_solids(np.concatenate([solids, walls]), (0.0, 12.0, 0.0, 12.0), RES, 0.2, BAND)
    assert grid.occupied.shape == (240, 240)
    path = shortest_path(grid, np.array([0.5, 0.5]), np.array([11.5, 11.5]))
    assert path is not None and path_length(path) > 11.0 * math.sqrt(2)
    assert all(grid.is_free(p) for p in densify(path, RES / 2))


def test_carrot_on_an_l_shaped_path():
    carrot = Carrot(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]]), 1.0)
    target, origin, direction = carrot.update(np.array([0.5, 0.1]))
    assert math.isclose(carrot.progress, 0.5)
    assert np.allclose(target, (1.5, 0.0)) and np.allclose(origin, (0, 0)) and np.allclose(direction, (1, 0))
    carrot.update(np.array([1.2, 0.05]))  # the search window reaches one lookahead ahead
    assert math.isclose(carrot.progress, 1.2)
    target, origin, direction = carrot.update(np.array([1.9, 0.15]))  # nearer the second leg
    assert math.isclose(carrot.progress, 2.15)
    assert np.allclose(target, (2.0, 1.15)) and np.allclose(origin, (2, 0)) and np.allclose(direction, (0, 1))
    target, _, _ = carrot.update(np.array([0.5, 0.0]))  # never backwards
    assert math.isclose(carrot.progress, 2.15) and np.allclose(target, (2.0, 1.15))
    target, _, _ = carrot.update(np.array([2.0, 3.9]))  # beyond the search window: no jump
    assert math.isclose(carrot.progress, 3.15)
    target, origin, direction = carrot.update(np.array([2.1, 1.9]))
    assert math.isclose(carrot.progress, 3.9)
    assert np.allclose(target, (2.0, 2.0))  # clipped at the goal
    target, _, direction = carrot.update(np.array([2.5, 3.0]))
    assert math.isclose(carrot.progress, 4.0) and np.allclose(target, (2.0, 2.0)) and np.allclose(direction, (0, 1))


def test_carrot_does_not_jump_to_a_nearby_later_stretch():
    u_path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 0.6], [0.0, 0.6]])  # passes back near the start
    carrot = Carrot(u_path, 1.0)
    target, _, _ = carrot.update(np.array([0.2, 0.45]))  # nearer the return leg than the first one
    assert math.isclose(carrot.progress, 0.2) and np.allclose(target, (1.2, 0.0))
    previous = carrot.progress
    for x in np.linspace(0.2, 3.0, 15):
        carrot.update(np.array([x, 0.1]))
        assert carrot.progress >= previous
        previous = carrot.progress
    assert math.isclose(carrot.progress, 3.1)  # (3, 0.1) lies on the second leg
