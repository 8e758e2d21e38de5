"""The obstacle library: collision geometry against MuJoCo's own distance query and ray casts,
the table overhang, agreement with WorldChecker, exact footprint distances, and from_spec errors."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from depthnav import objects
from depthnav.collision import WorldChecker, checked_radius
from depthnav.config import RobotConfig
from depthnav.errors import DepthnavError
from depthnav.objects import (BOX, CYLINDER, SolidChecker, box, can, cylinder, footprint_distance,
                              footprint_gap, footprint_radius, footprints_overlap, from_spec, in_band,
                              low, mjcf_geoms, pole, sample_object, table, wall)

ROBOT = RobotConfig()
RADIUS, BOTTOM, TOP = checked_radius(ROBOT), ROBOT.floor_tolerance, ROBOT.height  # 0.198, 0.03, 0.48
CHECKER = SolidChecker(RADIUS, BOTTOM, TOP)
NEAR_CONTACT = 2e-3  # MuJoCo's convex solver is approximate this close to contact

OBJECTS = {
    "cylinder": cylinder(0.4, -0.2, 0.3, 0.8),
    "can": can(1.0, 0.5),
    "pole": pole(-0.3, 0.2),
    "box": box(0.2, 0.1, 0.9, 0.5, 0.7, yaw=0.6),
    "shelf": box(0.0, 0.0, 0.8, 0.6, 0.3, yaw=-1.1, z_bottom=0.35),  # floats: hit from above only
    "table": table(0.1, -0.1, 1.2, 0.8, 0.44, yaw=0.4),
    "low": low(0.0, 0.0, 0.6, 0.4, 0.08, yaw=-0.7),
    "wall": wall(-1.0, -0.5, 1.5, 0.8),
}


def _mujoco_world(solids: np.ndarray) -> tuple[mujoco.MjModel, mujoco.MjData, list[int], int]:
    """The object's geoms and the checked cylinder on a mocap body; returns the model, its data,
    the object's geom ids and the robot's geom id."""
    xml = f"""<mujoco><worldbody>
{mjcf_geoms(solids)}
    <body name="robot" mocap="true">
      <geom name="robot" type="cylinder" size="{RADIUS!r} {(TOP - BOTTOM) / 2!r}"
            pos="0 0 {(TOP + BOTTOM) / 2!r}"/>
    </body>
  </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"obj{i}") for i in range(len(solids))]
    robot = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "robot")
    assert min(ids) >= 0 and robot >= 0
    return model, mujoco.MjData(model), ids, robot


def _mujoco_distances(solids: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """(P, n) signed distances from mj_geomDistance between the robot at each pose and each solid
    (negative: penetration), capped at 1 m."""
    model, data, ids, robot = _mujoco_world(solids)
    out = np.zeros((len(poses), len(ids)))
    for k, (x, y, heading) in enumerate(poses):
        data.mocap_pos[0] = (x, y, 0.0)
        data.mocap_quat[0] = (math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2))
        mujoco.mj_kinematics(model, data)
        for j, g in enumerate(ids):
            out[k, j] = mujoco.mj_geomDistance(model, data, g, robot, 1.0, None)
    return out


def _poses_near(solids: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    centre = solids[:, 1:3].mean(axis=0)
    reach = footprint_radius(solids) + RADIUS + 0.2
    return np.column_stack([rng.uniform(centre[0] - reach, centre[0] + reach, n),
                            rng.uniform(centre[1] - reach, centre[1] + reach, n),
                            rng.uniform(-np.pi, np.pi, n)])


def _under_table_top(solids: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Poses between the legs of ``table(...)`` solids, clear of the legs by 1 cm."""
    top = solids[-1]
    leg = 2 * solids[0, objects.HALF_A]
    u = rng.uniform(-1, 1, n) * (top[objects.HALF_A] - leg - RADIUS - 0.01)
    v = rng.uniform(-1, 1, n) * (top[objects.HALF_B] - leg - RADIUS - 0.01)
    c, s = math.cos(top[objects.YAW]), math.sin(top[objects.YAW])
    return np.column_stack([top[1] + c * u - s * v, top[2] + s * u + c * v, rng.uniform(-np.pi, np.pi, n)])


@pytest.mark.parametrize("name", list(OBJECTS))
def test_solid_checker_agrees_with_mujoco_distance_query(name):
    solids = OBJECTS[name]
    rng = np.random.default_rng(sum(map(ord, name)))
    poses = _poses_near(solids, 400, rng)
    if name == "table":
        poses = np.concatenate([poses, _under_table_top(solids, 100, rng)])
    ours = CHECKER.check(poses, solids)
    theirs = _mujoco_distances(solids, poses).min(axis=1) < 0
    band = in_band(solids, BOTTOM, TOP)
    assert band.all()  # every test object reaches into the robot's band (edges are tested apart)
    gaps = footprint_distance(solids, poses[:, :2]) - RADIUS
    far = np.abs(gaps).min(axis=1) >= NEAR_CONTACT
    assert far.sum() > 0.95 * len(poses)
    mismatch = np.nonzero(far & (ours != theirs))[0]
    assert mismatch.size == 0, (name, poses[mismatch[:5]], ours[mismatch[:5]])
    assert ours[far].sum() > 40 and (~ours[far]).sum() > 40  # both outcomes were compared


def test_between_the_legs_only_the_table_top_is_hit():
    solids = OBJECTS["table"]
    poses = _under_table_top(solids, 50, np.random.default_rng(5))
    dist = _mujoco_distances(solids, poses)
    assert (dist[:, :4] > 0.01).all() and (dist[:, 4] < -0.03).all()
    assert CHECKER.check(poses, solids).all()
    assert not CHECKER.check(poses, solids[:4]).any()


def test_table_overhang_hits_the_upper_body_and_a_high_table_or_floor_strip_does_not():
    pose = np.array([1.0, 0.0, 0.3])
    overhang = table(1.0, 0.0, 1.2, 0.8, 0.44)
    assert overhang[-1, objects.Z_BOTTOM] == pytest.approx(0.40) and 0.40 < TOP
    assert CHECKER.check(pose, overhang)
    assert not CHECKER.check(pose, table(1.0, 0.0, 1.2, 0.8, 0.60))  # underside 0.56 m > 0.48 m
    assert not CHECKER.check(pose, low(1.0, 0.0, 0.6, 0.6, height=0.02))  # under the floor tolerance
    assert CHECKER.check(pose, low(1.0, 0.0, 0.6, 0.6))  # 0.08 m: hit, though the camera misses it
    # The band is open: solids that only touch it are free.
    assert not CHECKER.check(pose, box(1.0, 0.0, 0.5, 0.5, BOTTOM))
    assert not CHECKER.check(pose, box(1.0, 0.0, 0.5, 0.5, 0.2, z_bottom=TOP))
    assert CHECKER.check(pose, box(1.0, 0.0, 0.5, 0.5, 0.2, z_bottom=TOP - 1e-9))
    # So is the footprint test: exactly touching is free (exact binary arithmetic here).
    quarter = SolidChecker(0.25, BOTTOM, TOP)
    square, disc = box(0.0, 0.0, 1.0, 1.0, 1.0), cylinder(0.0, 0.0, 0.25, 1.0)
    assert list(quarter.check([[0.75, 0.0, 0.0], [0.5, -0.75, 0.0], [0.7499, 0.2, 0.0]], square)) == [False, False, True]
    assert list(quarter.check([[0.5, 0.0, 0.0], [0.0, -0.4999, 0.0]], disc)) == [False, True]


def test_cylinders_agree_exactly_with_world_checker():
    rng = np.random.default_rng(3)
    obstacles = np.column_stack([rng.uniform(0, 4, 12), rng.uniform(-2, 2, 12),
                                 rng.uniform(0.05, 0.4, 12), rng.uniform(0.01, 1.0, 12)])
    obstacles[0, 3] = BOTTOM  # exactly at the floor tolerance: free for both
    obstacles[1, 2:] = (objects.CAN_RADIUS, objects.CAN_HEIGHT)
    solids = np.concatenate([cylinder(x, y, r, h) for x, y, r, h in obstacles])
    poses = np.column_stack([rng.uniform(-0.5, 4.5, 20000), rng.uniform(-2.5, 2.5, 20000),
                             rng.uniform(-np.pi, np.pi, 20000)])
    # Poses exactly at the reach of an obstacle, where the strict comparison decides.
    angles = rng.uniform(-np.pi, np.pi, 200)
    reach = RADIUS + obstacles[1, 2]
    rim = np.column_stack([obstacles[1, 0] + reach * np.cos(angles),
                           obstacles[1, 1] + reach * np.sin(angles), angles])
    poses = np.concatenate([poses, rim]).reshape(20, -1, 3)
    ours = CHECKER.check(poses, solids)
    world = WorldChecker(ROBOT).check(poses, obstacles)
    assert ours.shape == (20, 1010)
    assert np.array_equal(ours, world) and 1000 < world.sum() < 19000
    assert np.array_equal(CHECKER.check(poses, can(2.0, 0.5)),
                          WorldChecker(ROBOT).check(poses, [[2.0, 0.5, 0.229, 0.737]]))


def _boundary(solid: np.ndarray, n: int) -> np.ndarray:
    """(n, 2) points along a solid's footprint outline, built from its corners or its circle."""
    t = np.linspace(0.0, 1.0, n, endpoint=False)
    kind, x, y, _, _, a, b, yaw = solid
    if kind == CYLINDER:
        return np.column_stack([x + a * np.cos(2 * np.pi * t), y + a * np.sin(2 * np.pi * t)])
    rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    corners = np.array([[x, y]]) + np.array([[a, b], [-a, b], [-a, -b], [a, -b]]) @ rot.T
    side = np.floor(t * 4).astype(int)
    frac = (t * 4 - side)[:, None]
    return corners[side] * (1 - frac) + corners[(side + 1) % 4] * frac


def _inside(solid: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Whether points lie strictly inside the footprint, by cross products with its edges."""
    outline = _boundary(solid, 4) if solid[0] == BOX else None
    if outline is None:
        return np.hypot(points[:, 0] - solid[1], points[:, 1] - solid[2]) < solid[5]
    edges = np.roll(outline, -1, axis=0) - outline
    rel = points[:, None, :] - outline[None]
    cross = edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0]
    return (cross > 0).all(axis=1)


def _nearest(outline: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest outline sample, in chunks of 100 points."""
    return np.concatenate([np.hypot(chunk[:, None, 0] - outline[:, 0], chunk[:, None, 1] - outline[:, 1]).min(axis=1)
                           for chunk in np.array_split(points, max(1, len(points) // 100))])


def test_footprint_distance_matches_brute_force_outline_sampling():
    rng = np.random.default_rng(4)
    solids = np.concatenate([cylinder(0.3, -0.2, 0.35, 1.0), box(-0.1, 0.2, 1.0, 0.4, 1.0, yaw=0.7),
                             box(0.0, 0.0, 0.3, 0.8, 1.0, yaw=-2.5)])
    points = rng.uniform(-1.0, 1.0, (600, 2))
    ours = footprint_distance(solids, points.reshape(20, 30, 2)).reshape(600, 3)
    for j, solid in enumerate(solids):
        outline = _boundary(solid, 20000)  # spacing under 0.2 mm
        inside = _inside(solid, points)
        assert 20 < inside.sum() < 580
        assert (ours[inside, j] == 0).all()
        assert np.allclose(ours[~inside, j], _nearest(outline, points[~inside]), atol=1e-4, rtol=0)


def test_footprints_overlap_on_touching_and_separated_pairs():
    g, s2 = 1e-3, math.sqrt(2)
    square = box(0.0, 0.0, 1.0, 1.0, 1.0)
    cases = [  # pairs whose footprints are exactly g apart
        (cylinder(0, 0, 0.2, 1), cylinder(0.5 + g, 0, 0.3, 1)),
        (square, cylinder(0.5 + (0.3 + g) / s2, 0.5 + (0.3 + g) / s2, 0.3, 1)),  # at the corner
        (square, cylinder(0.2, -0.5 - 0.3 - g, 0.3, 1)),  # at a face
        (square, box(0.5 + g + 0.5 * s2, 0.3, 1.0, 1.0, 1.0, yaw=np.pi / 4)),  # corner to face
        (square, box(1.0 + g / s2, 1.0 + g / s2, 1.0, 1.0, 1.0)),  # corner to corner
        (box(0, 0, 2, 0.2, 1, yaw=np.pi / 4),  # parallel diagonal slabs: their boxes overlap
         box(-(0.2 + g) / s2, (0.2 + g) / s2, 2, 0.2, 1, yaw=np.pi / 4)),
    ]
    for a, b in cases:
        assert footprint_gap(a, b) == pytest.approx(g, abs=1e-12)
        assert footprint_gap(b, a) == pytest.approx(g, abs=1e-12)
        assert not footprints_overlap(a, b) and not footprints_overlap(a, b, margin=0.9 * g)
        assert footprints_overlap(a, b, margin=1.1 * g) and footprints_overlap(b, a, margin=1.1 * g)
    # Overlapping and touching pairs, including a cross where no corner is inside the other box.
    touching = [(box(0, 0, 2, 0.2, 1), box(0, 0, 0.2, 2, 1)),
                (box(0, 0, 2, 0.2, 1, yaw=0.3), box(0.1, 0, 0.2, 2, 1, yaw=0.3)),
                (cylinder(0, 0, 0.2, 1), cylinder(0.5, 0, 0.3, 1)),  # exactly touching
                (square, box(1.0, 0.2, 1.0, 1.0, 1.0)),  # sharing part of a side
                (square, cylinder(0.1, 0.1, 0.1, 1)),  # inside
                (table(0, 0, 1.2, 0.8, 0.44), can(0, 0))]  # under the top
    for a, b in touching:
        assert footprint_gap(a, b) == 0.0 and footprints_overlap(a, b) and footprints_overlap(b, a)
    assert footprint_gap(square, np.zeros((0, 8))) == math.inf


def test_footprint_gap_matches_brute_force_on_random_pairs():
    rng = np.random.default_rng(6)
    kinds = ["box", "cylinder", "low", "wall"]
    checked = 0
    for _ in range(60):
        a = sample_object(kinds[rng.integers(4)], 0.0, 0.0, rng)
        b = sample_object(kinds[rng.integers(4)], *rng.uniform(-1.5, 1.5, 2), rng)
        gap = footprint_gap(a, b)
        outline_a, outline_b = _boundary(a[0], 4000), _boundary(b[0], 4000)
        brute = min(_nearest(outline_b, outline_a[::4]).min(), _nearest(outline_a, outline_b[::4]).min())
        if gap > 0:
            assert gap == pytest.approx(brute, abs=2e-3)
            assert not _inside(b[0], outline_a).any() and not _inside(a[0], outline_b).any()
            checked += 1
        else:
            contained = _inside(b[0], a[0:1, 1:3]).any() or _inside(a[0], b[0:1, 1:3]).any()
            assert brute < 2e-3 or contained
    assert checked > 15


def test_footprint_radius():
    t = table(1.0, 2.0, 1.2, 0.8, 0.44, yaw=0.9)
    assert footprint_radius(t) == pytest.approx(math.hypot(0.6, 0.4), abs=1e-12)
    assert footprint_radius(box(3, 1, 0.6, 0.4, 1, yaw=2.0)) == pytest.approx(math.hypot(0.3, 0.2))
    assert footprint_radius(cylinder(3, 1, 0.25, 1)) == 0.25
    assert footprint_radius(wall(0, 0, 3, 4)) == pytest.approx(math.hypot(2.5, 0.05))
    pair = np.concatenate([cylinder(0, 0, 0.1, 1), cylinder(1, 0, 0.3, 1)])  # centre (0.5, 0)
    assert footprint_radius(pair) == pytest.approx(0.8)


def test_mjcf_round_trips_every_solid_exactly():
    solids = np.concatenate([OBJECTS["table"], OBJECTS["can"], OBJECTS["wall"], OBJECTS["shelf"]])
    model = mujoco.MjModel.from_xml_string(
        f'<mujoco><compiler angle="degree"/><worldbody>{mjcf_geoms(solids, prefix="o")}</worldbody></mujoco>')
    for i, (kind, x, y, z0, z1, a, b, yaw) in enumerate(solids):
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"o{i}")
        assert model.geom_type[g] == (mujoco.mjtGeom.mjGEOM_CYLINDER if kind == CYLINDER
                                      else mujoco.mjtGeom.mjGEOM_BOX)
        expected = [a, (z1 - z0) / 2, 0.0] if kind == CYLINDER else [a, b, (z1 - z0) / 2]
        assert np.array_equal(model.geom_size[g], expected)
        assert np.array_equal(model.geom_pos[g], [x, y, (z0 + z1) / 2])
        w, _, _, z = model.geom_quat[g]
        assert 2 * math.atan2(z, w) == pytest.approx(yaw, abs=1e-12)  # radians whatever the compiler


def _slab_distance(solid: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> float:
    """Where a ray first enters a box solid, by the slab method in the box's frame."""
    _, x, y, z0, z1, a, b, yaw = solid
    c, s = math.cos(yaw), math.sin(yaw)
    rel = origin - [x, y, (z0 + z1) / 2]
    o = np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2]])
    d = np.array([c * direction[0] + s * direction[1], -s * direction[0] + c * direction[1], direction[2]])
    half = np.array([a, b, (z1 - z0) / 2])
    with np.errstate(divide="ignore"):
        t0, t1 = (-half - o) / d, (half - o) / d
    enter, leave = np.minimum(t0, t1).max(), np.maximum(t0, t1).min()
    assert enter <= leave, "the test ray must hit the box"
    return float(enter)


def _ray(solids: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> float:
    model = mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{mjcf_geoms(solids)}</worldbody></mujoco>")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    geomid = np.zeros(1, dtype=np.int32)
    return mujoco.mj_ray(model, data, origin, direction, None, 1, -1, geomid)


@pytest.mark.parametrize("name", ["box", "wall", "low", "shelf", "cylinder", "can", "pole", "table"])
def test_raycast_sees_each_object_at_the_analytic_distance(name):
    solids = OBJECTS[name]
    rng = np.random.default_rng(sum(map(ord, name)) + 1)
    target = solids[-1]  # the table's top; every other object is one solid
    z = {"low": 0.05, "shelf": 0.5, "table": 0.42}.get(name, 0.3)
    centre = np.array([target[1], target[2], z])
    for angle in rng.uniform(-np.pi, np.pi, 10):
        toward = -np.array([math.cos(angle), math.sin(angle), 0.0])
        origin = centre - (2.0 + footprint_radius(target)) * toward
        expected = (_slab_distance(target, origin, toward) if target[0] == BOX
                    else 2.0 + footprint_radius(target) - target[5])
        assert _ray(solids, origin, toward) == pytest.approx(expected, abs=1e-6)
    if target[0] == BOX:  # square on to the face of the box's own x axis, from 2 m
        normal = np.array([math.cos(target[7]), math.sin(target[7]), 0.0])
        origin = centre + (target[5] + 2.0) * normal
        assert _ray(solids, origin, -normal) == pytest.approx(2.0, abs=1e-6)
    above = centre + [0.0, 0.0, target[4] - z + 0.01]
    assert _ray(solids, above - 3.0 * toward, toward) == -1.0  # over the top: nothing


def test_constructors_build_the_documented_solids():
    t = table(1.0, 2.0, 1.2, 0.8, 0.44, yaw=0.5)
    assert t.shape == (5, 8) and (t[:, 0] == BOX).all() and (t[:, 7] == 0.5).all()
    assert np.allclose(t[:4, 3:7], [0.0, 0.40, 0.025, 0.025]) and np.allclose(t[4, 3:7], [0.40, 0.44, 0.6, 0.4])
    # The legs stand inside the top's corners, inset by half a leg.
    assert np.allclose(footprint_distance(t[4], t[:4, 1:3]), 0.0)
    corners = _boundary(t[4], 4)
    legs = footprint_distance(t[:4], corners)
    assert np.allclose(np.sort(legs, axis=1)[:, 0], 0.0)  # each corner of the top is a leg's corner
    w = wall(1.0, 1.0, 1.0, 4.0, thickness=0.2, height=2.0)
    assert np.allclose(w, [[BOX, 1.0, 2.5, 0.0, 2.0, 1.5, 0.1, np.pi / 2]])
    assert np.array_equal(can(1, 2), [[CYLINDER, 1, 2, 0, 0.737, 0.229, 0, 0]])
    assert np.array_equal(pole(1, 2), cylinder(1, 2, 0.03, 1.5))
    assert np.array_equal(low(1, 2, 0.5, 0.4), box(1, 2, 0.5, 0.4, 0.08))


def test_sample_object_respects_the_documented_ranges():
    rng = np.random.default_rng(8)
    for _ in range(40):
        c = sample_object("cylinder", 1.0, 2.0, rng)[0]
        assert 0.1 <= c[5] <= 0.35 and 0.5 <= c[4] <= 1.0 and (c[1], c[2]) == (1.0, 2.0)
        p = sample_object("pole", 0, 0, rng)[0]
        assert 0.02 <= p[5] <= 0.05 and 1.0 <= p[4] <= 2.0
        b = sample_object("box", 0, 0, rng)[0]
        assert 0.15 <= min(b[5:7]) and max(b[5:7]) <= 0.5 and 0.4 <= b[4] <= 1.0
        lo = sample_object("low", 0, 0, rng)[0]
        assert 0.15 <= min(lo[5:7]) and max(lo[5:7]) <= 0.4 and 0.05 <= lo[4] <= 0.12
        t = sample_object("table", 3.0, -1.0, rng)
        assert t.shape == (5, 8) and 0.4 <= t[4, 5] <= 0.7 and 0.25 <= t[4, 6] <= 0.45
        assert 0.36 <= t[4, 3] and t[4, 4] <= 0.46 and t[4, 4] - t[4, 3] == pytest.approx(0.04)
        assert 0.297 < t[4, 3] < TOP  # an overhang above the camera, below the robot's top
        assert np.allclose(t[:, 1:3].mean(axis=0), (3.0, -1.0))
        wl = sample_object("wall", 0, 0, rng)[0]
        assert 0.5 <= wl[5] <= 1.5 and wl[6] == pytest.approx(0.05) and np.allclose(wl[1:3], 0, atol=1e-12)
    assert np.array_equal(sample_object("can", 1, 2, rng), can(1, 2))
    with pytest.raises(DepthnavError, match="unknown object kind 'crate'"):
        sample_object("crate", 0, 0, rng)


def test_from_spec_builds_each_kind_with_the_constructors_defaults():
    spec = {"kind": "box", "x": 3, "y": 1, "length": 0.6, "width": 0.4, "height": 0.8, "yaw": 0.3}
    assert np.array_equal(from_spec(spec), box(3, 1, 0.6, 0.4, 0.8, yaw=0.3))
    assert np.array_equal(from_spec({"kind": "table", "x": 1, "y": 0, "length": 1.2, "width": 0.8,
                                     "height": 0.44}), table(1, 0, 1.2, 0.8, 0.44))
    assert np.array_equal(from_spec({"kind": "wall", "x0": 0, "y0": 2, "x1": 4, "y1": 2, "thickness": 0.2,
                                     "height": 1.5}), wall(0, 2, 4, 2, 0.2, 1.5))
    assert np.array_equal(from_spec({"kind": "can", "x": 1, "y": 2}), can(1, 2))
    assert np.array_equal(from_spec({"kind": "pole", "x": 1, "y": 2, "height": 2}), pole(1, 2, height=2.0))
    assert np.array_equal(from_spec({"kind": "low", "x": 1, "y": 2, "length": 0.5, "width": 0.5}),
                          low(1, 2, 0.5, 0.5))
    assert np.array_equal(from_spec({"kind": "cylinder", "x": 1, "y": 2, "radius": 0.2, "height": 0.5,
                                     "z_bottom": 0.1}), cylinder(1, 2, 0.2, 0.5, z_bottom=0.1))


@pytest.mark.parametrize("spec, message", [
    ({"kind": "box", "x": 3, "y": 1, "length": -1, "width": 0.4, "height": 0.8},
     "object 3 (box): length must be a positive number of metres; got -1"),
    ({"kind": "crate", "x": 3, "y": 1}, "object 3: unknown kind 'crate'; use one of can, cylinder, pole"),
    ({"x": 3, "y": 1}, "object 3: missing key kind"),
    ({"kind": "cylinder", "x": 0, "y": 0, "radius": float("nan"), "height": 1},
     "object 3 (cylinder): radius must be a positive number of metres; got nan"),
    ({"kind": "cylinder", "x": 0, "y": float("inf"), "radius": 0.2, "height": 1},
     "object 3 (cylinder): y must be a finite number of metres; got inf"),
    ({"kind": "box", "x": 0, "y": 0, "length": 1, "width": 1, "height": 1, "yaw": "north"},
     "object 3 (box): yaw must be a finite number of radians; got 'north'"),
    ({"kind": "pole", "x": 0, "y": 0, "radius": True}, "object 3 (pole): radius must be a positive"),
    ({"kind": "box", "x": 0, "y": 0, "lenght": 1, "width": 1, "height": 1},
     "object 3 (box): unknown key 'lenght'; use kind, x, y, length, width"),
    ({"kind": "box", "x": 0, "y": 0, "length": 1, "height": 1}, "object 3 (box): missing key width"),
    ({"kind": "box", "x": 0, "y": 0, "length": 1, "width": 0, "height": 1}, "object 3 (box): width must be a positive"),
    ({"kind": "box", "x": 0, "y": 0, "length": 1, "width": 1, "height": 1, "z_bottom": -0.1},
     "object 3 (box): z_bottom must be a non-negative number of metres; got -0.1"),
    ({"kind": "table", "x": 0, "y": 0, "length": 1, "width": 1, "height": 0.4, "top": 0.5},
     "object 3 (table): top (0.5) must be thinner than height (0.4)"),
    ({"kind": "table", "x": 0, "y": 0, "length": 1, "width": 0.08, "height": 0.4},
     "object 3 (table): leg (0.05) must be at most half of length and width"),
    ({"kind": "wall", "x0": 1, "y0": 1, "x1": 1, "y1": 1}, "object 3 (wall): the end points"),
    (["box"], "object 3: must be a mapping"),
])
def test_from_spec_rejects_bad_input_with_one_line_naming_the_key(spec, message):
    with pytest.raises(DepthnavError) as info:
        from_spec(spec, where="object 3")
    text = str(info.value)
    assert text.startswith(message), text
    assert "\n" not in text and ";" in text  # one line: the problem, then the fix


@pytest.mark.parametrize("name", ["can", "box", "wall", "table"])
def test_solid_checker_agrees_with_mujoco_a_tenth_of_a_millimetre_from_contact(name):
    """MuJoCo's distances are good to about 1e-6 m, so poses 0.1 mm inside or outside an outline
    (a face, a corner or the circle) must agree too."""
    target = OBJECTS[name][-1]
    rng = np.random.default_rng(9)
    side = rng.choice([-1e-4, 1e-4], 200)
    angle = rng.uniform(0, 2 * np.pi, 200)
    c, s = math.cos(target[7]), math.sin(target[7])
    reach = RADIUS + side
    if target[0] == CYLINDER:
        u, v = (target[5] + reach) * np.cos(angle), (target[5] + reach) * np.sin(angle)
    else:  # off the +x face, off the +y face, or off the (+x, +y) corner
        a, b, f = target[5], target[6], rng.uniform(-1, 1, 200)
        case, phi = np.arange(200) % 3, angle / 4  # phi in [0, pi / 2)
        u = np.choose(case, [a + reach, f * a, a + reach * np.cos(phi)])
        v = np.choose(case, [f * b, b + reach, b + reach * np.sin(phi)])
    poses = np.column_stack([target[1] + c * u - s * v, target[2] + s * u + c * v, angle])
    ours = CHECKER.check(poses, OBJECTS[name][-1:])
    theirs = _mujoco_distances(OBJECTS[name][-1:], poses)[:, 0] < 0
    assert np.array_equal(ours, theirs) and np.array_equal(ours, side < 0)
