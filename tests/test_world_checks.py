"""The compiled world checks against plain formulas: SolidChecker's broad phase and kernel give
the answers of testing every pose against every solid, bit for bit (strict `<` at the reach, the
height band, any pose shape, worlds that change), and footprint_distance equals the closed form."""

import math

import numpy as np
import pytest

from depthnav.config import GenerateConfig, NavigateConfig, load_config
from depthnav.navigate.worlds import episode_world
from depthnav.objects import BOX, CYLINDER, SolidChecker, box, box_corners, cylinder, footprint_distance

ROBOT = GenerateConfig().robot
BAND = (0.03, 0.48)


def reference_check(radius, bottom, top, poses, solids):
    """Every pose against every solid, from the formulas: a solid counts when z_top > bottom and
    z_bottom < top; a cylinder when the squared centre distance is below (radius + r)^2; a box
    when the squared distance from the pose to its rectangle (in its own frame) is below
    radius^2."""
    poses = np.asarray(poses, dtype=float)
    px, py = poses[..., 0], poses[..., 1]
    hit = np.zeros(px.shape, bool)
    for kind, x, y, z0, z1, a, b, yaw in np.asarray(solids, dtype=float).reshape(-1, 8):
        if not (z1 > bottom and z0 < top):
            continue
        ex, ey = px - x, py - y
        if kind == CYLINDER:
            reach = radius + a
            hit |= ex * ex + ey * ey < reach * reach
        else:
            c, s = math.cos(yaw), math.sin(yaw)
            u = np.maximum(np.abs(ex * c + ey * s) - a, 0.0)
            v = np.maximum(np.abs(ey * c - ex * s) - b, 0.0)
            hit |= u * u + v * v < radius * radius
    return hit


def reference_distance(solids, points):
    """(..., n) floor distance from points (..., 2) to each solid's circle or turned rectangle."""
    points = np.asarray(points, dtype=float)
    out = np.zeros(points.shape[:-1] + (len(solids),))
    for j, (kind, x, y, _, _, a, b, yaw) in enumerate(solids):
        ex, ey = points[..., 0] - x, points[..., 1] - y
        if kind == CYLINDER:
            out[..., j] = np.maximum(np.sqrt(ex * ex + ey * ey) - a, 0.0)
            continue
        u = np.maximum(np.abs(ex * np.cos(yaw) + ey * np.sin(yaw)) - a, 0.0)
        v = np.maximum(np.abs(ey * np.cos(yaw) - ex * np.sin(yaw)) - b, 0.0)
        out[..., j] = np.sqrt(u * u + v * v)
    return out


def random_solids(rng, n):
    """n cylinders and turned boxes over a 12 x 8 m floor, some of them long walls, some outside
    the height band (below it, above it, or exactly touching it); the first one inside it."""
    rows = []
    for i in range(n):
        x, y = rng.uniform(-6, 6), rng.uniform(-4, 4)
        z0, z1 = [(0.0, 0.8), (0.0, BAND[0]), (BAND[1], 1.2), (0.5, 0.9), (0.0, 0.02)][rng.integers(5) if i else 0]
        if rng.random() < 0.4:
            rows.append([CYLINDER, x, y, z0, z1, rng.uniform(0.05, 0.6), 0.0, 0.0])
        else:
            a, b = (rng.uniform(2, 6), 0.05) if rng.random() < 0.2 else rng.uniform(0.05, 0.8, 2)
            rows.append([BOX, x, y, z0, z1, a, b, rng.uniform(-np.pi, np.pi)])
    return np.array(rows)


def boundary_poses(rng, solids, radius, n):
    """Uniform poses, poses near every solid's reach (either side by a few ulps or exactly on it)
    and poses just inside the reach at the extremes along x and y (where a too tight broad phase
    would drop the solid)."""
    out = [np.column_stack([rng.uniform(-8, 8, n), rng.uniform(-6, 6, n), np.zeros(n)])]
    axes = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]) * radius * (1 - 1e-12)
    for kind, x, y, _, _, a, b, yaw in solids:
        t = rng.uniform(-np.pi, np.pi, 8)
        if kind == CYLINDER:
            d = (radius + a) * (1 + rng.choice([-2e-16, 0.0, 2e-16, 1e-9, -1e-9], 8))
            ox, oy = d * np.cos(t), d * np.sin(t)
            extremes = np.array([[x, y]]) + axes * (radius + a) / radius
        else:  # on the grown rectangle's straight sides, in the box's frame, then turned
            lx = np.where(rng.random(8) < 0.5, rng.uniform(-a, a, 8), np.sign(np.cos(t)) * (a + radius))
            ly = np.where(np.abs(lx) < a, np.sign(np.sin(t)) * (b + radius), rng.uniform(-b, b, 8))
            ox, oy = lx * math.cos(yaw) - ly * math.sin(yaw), lx * math.sin(yaw) + ly * math.cos(yaw)
            corners = box_corners(np.array([kind, x, y, 0, 0, a, b, yaw]))
            extremes = (corners[:, None] + axes[None]).reshape(-1, 2)
        out.append(np.column_stack([x + ox, y + oy, t]))
        out.append(np.column_stack([extremes, np.zeros(len(extremes))]))
    return np.concatenate(out)


@pytest.mark.parametrize("seed", range(6))
def test_random_worlds_give_the_answers_of_the_plain_formulas(seed):
    rng = np.random.default_rng(seed)
    solids = random_solids(rng, [1, 3, 20, 60, 150, 400][seed])
    radius = [0.178, 0.198, 0.05, 0.5, 1.5, 0.198][seed]
    checker = SolidChecker(radius, *BAND)
    poses = boundary_poses(rng, solids, radius, 4000)
    expected = reference_check(radius, *BAND, poses, solids)
    assert 0 < expected.sum() < len(poses)
    assert np.array_equal(checker.check(poses, solids), expected)
    for pose in poses[rng.choice(len(poses), 300)]:  # one pose at a time, as the bumper does
        assert checker.check(pose[None], solids)[0] == reference_check(radius, *BAND, pose[None], solids)[0]


@pytest.mark.parametrize("world", ["sector_dense", "forest"])
def test_the_bumper_in_navigation_worlds_gives_the_plain_answers(world):
    cfg = load_config(NavigateConfig, None, [f"world={world}"])
    scene = episode_world(cfg, ROBOT, "dense", 7, 0)
    bumper = SolidChecker(ROBOT.radius, 0.0, ROBOT.height)  # as navigate/episode.py builds it
    x0, x1, y0, y1 = scene.bounds
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(x0 - 1, x1 + 1, 20000), rng.uniform(y0 - 1, y1 + 1, 20000), np.zeros(20000)])
    expected = reference_check(ROBOT.radius, 0.0, ROBOT.height, poses, scene.solids)
    assert 0 < expected.sum() < len(poses)
    assert np.array_equal(bumper.check(poses, scene.solids), expected)
    got = [bumper.check(p[None], scene.solids)[0] for p in poses[:500]]
    assert np.array_equal(got, expected[:500])


def test_a_pose_exactly_at_the_reach_is_free_and_just_inside_collides():
    checker = SolidChecker(0.5, *BAND)
    can_ = cylinder(0.0, 0.0, 0.25, 0.8)  # reach 0.75: 0.75^2 is exact in binary
    inside = np.nextafter(0.75, 0.0)
    assert checker.check([[0.75, 0.0, 0.0], [0.0, -0.75, 1.0], [inside, 0.0, 0.0]], can_).tolist() == [False, False, True]
    crate = box(2.0, 1.0, 2.0, 1.0, 0.8)  # half-lengths 1 and 0.5, not turned: sides at 3.5 and 2.0 with r 0.5
    edge = [[3.5, 1.0, 0.0], [2.0, 2.0, 0.0], [0.5, 0.0, 0.0], [np.nextafter(3.5, 0.0), 1.0, 0.0]]
    assert checker.check(edge, crate).tolist() == [False, False, False, True]
    assert checker.check([[2.0, 1.0, 0.0]], crate).tolist() == [True]


def test_solids_outside_or_touching_the_band_are_ignored():
    checker = SolidChecker(0.2, *BAND)
    below = cylinder(1.0, 0.0, 0.3, BAND[0])  # top exactly at the band's bottom
    above = box(1.0, 0.0, 0.5, 0.5, 0.3, z_bottom=BAND[1])  # starts exactly at the band's top
    pose = [[1.0, 0.0, 0.0]]
    assert not checker.check(pose, np.concatenate([below, above])).any()
    reaching = cylinder(1.0, 0.0, 0.3, BAND[0] + 1e-9)
    assert checker.check(pose, np.concatenate([below, above, reaching])).all()


def test_empty_worlds_padding_rows_and_odd_poses():
    checker = SolidChecker(0.2, *BAND)
    assert checker.check(np.zeros((4, 5, 3)), np.zeros((0, 8))).shape == (4, 5)
    assert not checker.check(np.zeros((4, 5, 3)), np.zeros((0, 8))).any()
    world = np.concatenate([cylinder(0.0, 0.0, 0.3, 0.8), np.full((2, 8), np.nan)])  # a stored scene's padding
    odd = np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0], [np.inf, 0.0, 0.0], [0.0, -np.inf, 0.0], [0.1, 0.1, np.nan]])
    assert checker.check(odd, world).tolist() == [True, False, False, False, True]
    assert checker.check(np.zeros((0, 3)), world).shape == (0,)
    assert checker.check(np.zeros(3), world).shape == () and bool(checker.check(np.zeros(3), world))


def test_any_leading_shape_and_strided_poses():
    rng = np.random.default_rng(11)
    solids = random_solids(rng, 40)
    checker = SolidChecker(ROBOT.radius + ROBOT.safety_expansion, *BAND)
    states = rng.uniform(-6, 6, (6, 7, 9, 8))  # like trajectory states: the pose is a strided view
    for poses in (states[..., :3], states[0, 0, 0, :3], states[:, ::2, 3, 2:5], states[..., :3].tolist()):
        expected = reference_check(checker.radius, *BAND, poses, solids)
        got = checker.check(poses, solids)
        assert got.shape == np.shape(poses)[:-1] and np.array_equal(got, expected)


def test_the_answers_follow_the_world_when_it_changes_or_is_edited_in_place():
    rng = np.random.default_rng(5)
    checker = SolidChecker(0.198, *BAND)
    poses = rng.uniform(-6, 6, (3000, 3))
    a, b = random_solids(rng, 30), random_solids(rng, 5)
    for world in (a, b, a, a.copy(), b[:3]):
        assert np.array_equal(checker.check(poses, world), reference_check(0.198, *BAND, poses, world))
    a[:, 1] += 0.7  # the same array, moved in place
    a[:4, 5] *= 2.0
    assert np.array_equal(checker.check(poses, a), reference_check(0.198, *BAND, poses, a))


def test_dataset_labels_with_three_cans_give_the_plain_answers():
    rng = np.random.default_rng(8)
    checker = SolidChecker(ROBOT.radius + ROBOT.safety_expansion, ROBOT.floor_tolerance, ROBOT.height)
    poses = np.cumsum(rng.uniform(-0.02, 0.06, (51, 101, 3)), axis=1)
    for _ in range(20):
        cans = np.concatenate([cylinder(rng.uniform(1, 5), rng.uniform(-3, 3), 0.229, 0.737) for _ in range(3)])
        expected = reference_check(checker.radius, ROBOT.floor_tolerance, ROBOT.height, poses, cans)
        assert np.array_equal(checker.check(poses, cans), expected)


@pytest.mark.parametrize("shape", [(2,), (7, 2), (3, 4, 2), (0, 2)])
def test_footprint_distance_equals_the_closed_form(shape):
    rng = np.random.default_rng(len(shape))
    solids = random_solids(rng, 50)
    points = rng.uniform(-8, 8, shape)
    got = footprint_distance(solids, points)
    assert got.shape == shape[:-1] + (50,)
    assert np.allclose(got, reference_distance(solids, points), rtol=0.0, atol=1e-12)
    if got.size:
        assert (got == 0).any() or (got > 0).all()
    assert footprint_distance(np.zeros((0, 8)), points).shape == shape[:-1] + (0,)
    assert footprint_distance(solids[0], points).shape == shape[:-1] + (1,)


def test_footprint_distance_inside_on_and_off_a_turned_box():
    crate = box(1.0, 2.0, 2.0, 1.0, 0.8, yaw=math.pi / 2)  # long side along y after the turn
    got = footprint_distance(crate, [[1.0, 2.0], [1.0, 3.0], [1.0, 4.0], [2.5, 2.0], [1.5 + 3.0, 3.0 + 4.0]])[:, 0]
    assert np.allclose(got, [0.0, 0.0, 1.0, 1.0, 5.0], rtol=0.0, atol=1e-12)
