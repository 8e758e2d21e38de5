"""The indoor office floor of ``configs/worlds/indoor.yaml``: rooms joined by doors, every object
kind it lists, desks the robot passes under and chairs it cannot, and a short real run of it."""

import csv
import math

import numpy as np
import pytest
import yaml
from scipy import ndimage

from conftest import ROOT, cli
from depthnav import objects
from depthnav.collision import checked_radius
from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.navigate.episode import OUTCOMES
from depthnav.navigate.grid import OccupancyGrid
from depthnav.navigate.routing.astar import shortest_path
from depthnav.navigate.worlds.world_file import load_world_file

INDOOR = ROOT / "configs" / "worlds" / "indoor.yaml"
ROBOT = GenerateConfig().robot
BAND = (ROBOT.floor_tolerance, ROBOT.height)
ROUTE = NavigateConfig().planner.route
KINDS = {"table", "box", "cylinder", "can", "pole", "low"}
"""The kinds the file's comments list: desks and chairs (table), cabinets, bins, poles, a parcel."""
SHORT = (7, 9)
"""The episodes the CLI test drives: office A to the meeting room and the kitchen to the store,
each through a side door (the shortest of the file)."""


@pytest.fixture(scope="module")
def world():
    return load_world_file(INDOOR, ROBOT, ROUTE.resolution)


def _tables(world, under: bool) -> list[np.ndarray]:
    """The file's tables whose top's underside is above (``under``: desks) or below (chairs) the
    robot's top."""
    return [obj for obj, kind in zip(world.objects, world.kinds)
            if kind == "table" and (obj[4, objects.Z_BOTTOM] > ROBOT.height) == under]


def _doors(walls: np.ndarray) -> list[tuple[float, float, float, float]]:
    """The gaps between consecutive interior walls on one line, (x0, y0, x1, y1) metres: the
    doors (every interior wall of the file runs along x or along y)."""
    lines: dict[tuple[bool, float], list[tuple[float, float]]] = {}
    for w in walls:
        along_y = abs(math.sin(w[objects.YAW])) > 0.5
        mid, across = (w[objects.Y], w[objects.X]) if along_y else (w[objects.X], w[objects.Y])
        half = w[objects.HALF_A]
        lines.setdefault((along_y, round(float(across), 6)), []).append((mid - half, mid + half))
    doors = []
    for (along_y, across), spans in lines.items():
        spans.sort()
        for (_, end), (begin, _) in zip(spans, spans[1:]):
            if begin > end + 1e-9:
                doors.append((across, end, across, begin) if along_y else (end, across, begin, across))
    return doors


def test_the_floor_has_rooms_doors_every_kind_and_twenty_episodes(world):
    """Interior walls with door gaps of 0.9 to 1.2 m split the floor: with the doors shut it falls
    into rooms, and every episode starts in one and ends in another; with them open the
    walls-only map, inflated by the global path's full clearance, joins its start and goal (each
    door is wide enough for the robot with that margin on both sides)."""
    assert set(world.kinds) == KINDS
    assert len(world.episodes) >= 20
    doors = _doors(world.walls[4:])  # the boundary walls come first
    widths = [math.hypot(x1 - x0, y1 - y0) for x0, y0, x1, y1 in doors]
    assert len(doors) == 8 and all(0.9 <= w <= 1.2 + 1e-9 for w in widths), doors
    radius = checked_radius(ROBOT)
    shut = np.concatenate([world.walls, *(objects.wall(*door) for door in doors)])
    shut_grid = OccupancyGrid.from_solids(shut, world.bounds, ROUTE.resolution, radius, BAND)
    rooms, count = ndimage.label(~shut_grid.occupied)
    sizes = [np.sum(rooms == r) * ROUTE.resolution**2 for r in range(1, count + 1)]
    assert count == 7 and min(sizes) > 10.0, sizes  # six rooms and the corridor, each over 10 m2
    open_doors = OccupancyGrid.from_solids(world.walls, world.bounds, ROUTE.resolution, radius + ROUTE.clearance, BAND)
    visited = set()
    for e in world.episodes:
        a, b = (rooms[shut_grid.cell(p)] for p in (e.start[:2], e.goal))
        assert a and b and a != b, e  # each in a room, not the same one
        visited |= {a, b}
        assert shortest_path(open_doors, np.array(e.start[:2]), np.array(e.goal)) is not None, e
    assert visited == set(range(1, count + 1))  # every room is driven to or from


def _square_gap(px: float, py: float, box_row: np.ndarray) -> float:
    """Distance from (px, py) to a box solid's footprint, metres (the box's own frame)."""
    c, s = math.cos(box_row[objects.YAW]), math.sin(box_row[objects.YAW])
    dx, dy = px - box_row[objects.X], py - box_row[objects.Y]
    u, v = c * dx + s * dy, -s * dx + c * dy
    return math.hypot(max(abs(u) - box_row[objects.HALF_A], 0.0), max(abs(v) - box_row[objects.HALF_B], 0.0))


def test_a_desk_is_passed_under_and_a_chair_is_not(world):
    """At the centre of a desk (or of the meeting and cafe tables) the robot stands under the top,
    0.70 m up or more (above its 0.48 m), between the legs: free. At a chair's centre it stands
    between the legs too, but the seat (0.41 to 0.45 m) is in its height band: a collision, with
    the seat alone and not with the legs."""
    radius = checked_radius(ROBOT)
    checker = objects.SolidChecker(radius, *BAND)
    taller = objects.SolidChecker(radius, ROBOT.floor_tolerance, 1.0)
    desks, chairs = _tables(world, under=True), _tables(world, under=False)
    assert len(desks) >= 8 and len(chairs) >= 10
    for desk in desks:
        top = desk[4]
        pose = np.array([[top[objects.X], top[objects.Y], 0.0]])
        assert all(_square_gap(pose[0, 0], pose[0, 1], leg) > radius for leg in desk[:4])  # by hand
        assert _square_gap(pose[0, 0], pose[0, 1], top) == 0.0 and top[objects.Z_BOTTOM] > ROBOT.height
        assert not checker.check(pose, world.solids)[0]
        assert taller.check(pose, desk)[0]  # the top is over it: a 1 m robot would hit it
    for chair in chairs:
        seat = chair[4]
        pose = np.array([[seat[objects.X], seat[objects.Y], 0.0]])
        assert all(_square_gap(pose[0, 0], pose[0, 1], leg) > radius for leg in chair[:4])  # by hand
        assert BAND[0] < seat[objects.Z_BOTTOM] < BAND[1]
        assert checker.check(pose, world.solids)[0]
        assert checker.check(pose, chair[4:])[0] and not checker.check(pose, chair[:4])[0]


def test_the_cli_drives_two_episodes_of_the_file(tmp_path):
    """`depthnav navigate --world` on the file cut to two of its episodes: one CSV row each, with
    an outcome, and an episodes.yaml that gives back their starts and goals."""
    data = yaml.safe_load(INDOOR.read_text())
    data["episodes"] = [data["episodes"][i] for i in SHORT]
    world = tmp_path / "indoor.yaml"
    world.write_text(yaml.safe_dump(data, sort_keys=False))
    out = tmp_path / "run"
    proc = cli("navigate", "--world", str(world), "--planners", "exhaustive", "--knowledge", "costmap",
               "--set", "planner.exhaustive.angles=20", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    with open(out / "episodes.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["world"], r["planner"], r["knowledge"], r["scene"]) for r in rows] == \
        [("indoor", "exhaustive", "costmap", "0"), ("indoor", "exhaustive", "costmap", "1")]
    assert all(r["outcome"] in OUTCOMES and float(r["path_length_m"]) > 0 for r in rows), rows
    replay = yaml.safe_load((out / "episodes.yaml").read_text())["episodes"]
    assert [(e["start"], e["goal"]) for e in replay] == [(e["start"], e["goal"]) for e in data["episodes"]]
