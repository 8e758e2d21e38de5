"""The egocylindrical memory (depthnav.navigate.memory) against the exact world check
(SolidChecker on the scene's solids), the camera-only PiPS (PerceptionKnowledge) and a brute-force
projection, on scenes drawn by the analytic renderer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from depthnav.collision import checked_radius
from depthnav.config import GenerateConfig
from depthnav.config.planner import EgocylindricalConfig
from depthnav.labels import first_collision
from depthnav.navigate.geometry import to_world
from depthnav.navigate.knowledge import PerceptionKnowledge
from depthnav.navigate.memory import EgocylindricalKnowledge
from depthnav.navigate.memory_kernels import AZIMUTH_ERROR, azimuth, store_points
from depthnav.objects import SolidChecker, box, can, sample_object, table
from depthnav.sensor import make_renderer
from depthnav.trajectory import angle_grid, initial_state, integrate

EMBODIMENT = GenerateConfig()
ROBOT, CAMERA, LABELS = EMBODIMENT.robot, EMBODIMENT.camera, EMBODIMENT.labels
RADIUS = checked_radius(ROBOT)
WORLD = SolidChecker(RADIUS, ROBOT.floor_tolerance, ROBOT.height)


def memory(**overrides: float) -> EgocylindricalKnowledge:
    return EgocylindricalKnowledge(ROBOT, CAMERA, LABELS, EgocylindricalConfig(**overrides))


def look(knowledge, renderer, poses, t0: float = 0.0, dt: float = 0.1) -> tuple[np.ndarray, tuple]:
    """Render at each pose and hand the image to ``knowledge``; (the last image, its pose)."""
    for i, pose in enumerate(poses):
        pose = tuple(float(v) for v in pose)
        depth = renderer.render(None, pose)
        knowledge.observe(depth, pose, t0 + i * dt)
    return depth, pose


def camera_only(depth: np.ndarray, pose: tuple) -> PerceptionKnowledge:
    knowledge = PerceptionKnowledge(ROBOT, CAMERA, LABELS)
    knowledge.observe(depth, pose)
    return knowledge


def arcs(pose: tuple, speed: float, turn_rates: np.ndarray, n: int = 100, dt: float = 0.1) -> np.ndarray:
    """(A, n, 3) world poses along constant (speed, turn rate) arcs from ``pose``, closed form."""
    t = np.arange(n) * dt
    w = np.asarray(turn_rates, dtype=float)[:, None]
    heading = pose[2] + w * t
    straight = np.abs(w) < 1e-12
    w_safe = np.where(straight, 1.0, w)
    dx = np.where(straight, speed * t * math.cos(pose[2]), speed / w_safe * (np.sin(heading) - math.sin(pose[2])))
    dy = np.where(straight, speed * t * math.sin(pose[2]), speed / w_safe * (math.cos(pose[2]) - np.cos(heading)))
    return np.stack([pose[0] + dx, pose[1] + dy, heading], axis=-1)


def fan(pose: tuple, n: int = 200, speed: float = 0.4) -> np.ndarray:
    """(n, 100, 3) world poses: the exhaustive planner's candidates from ``pose`` at ``speed``."""
    traj = type(EMBODIMENT.trajectory)(**{**vars(EMBODIMENT.trajectory), "integration_dt": 0.05})
    state0 = initial_state(traj, n)
    state0[:, 3] = speed
    return to_world(integrate(traj, ROBOT, angle_grid(traj.max_angle, n), state0)[:, :100, :3], pose)


def world_first(poses: np.ndarray, solids: np.ndarray) -> np.ndarray:
    return first_collision(WORLD.check(poses, solids))


def scene(solids: np.ndarray):
    return make_renderer("analytic", ROBOT, CAMERA, 0, solids=solids)


def mixed_scene(rng: np.random.Generator, i: int) -> np.ndarray:
    """(n, 8) six objects of every kind ahead of the origin, some beside or beyond the view."""
    kinds = ("can", "cylinder", "pole", "box", "table", "low")
    return np.concatenate([sample_object(kinds[(i + k) % len(kinds)], rng.uniform(1.2, 4.5), rng.uniform(-1.8, 1.8),
                                         rng) for k in range(6)])


def test_on_one_image_the_memory_is_the_camera_check():
    """(c) A fresh memory holds one image's returns, each tested on its own ray as the camera
    check tests its pixel's: every pose of the exhaustive planner's 200 candidates gets the same
    answer, among objects of every kind (overhanging tables, low boxes under the view, poles)."""
    rng = np.random.default_rng(7)
    hits = 0
    for i in range(4):
        solids = mixed_scene(rng, i)
        mem = memory()
        depth, pose = look(mem, scene(solids), [(0.0, 0.0, 0.0)])
        candidates = fan(pose)
        ours, theirs = mem.collides(candidates), camera_only(depth, pose).collides(candidates)
        assert np.array_equal(ours, theirs), np.argwhere(ours != theirs)[:10]
        assert np.array_equal(mem.first_collision(candidates), first_collision(ours))
        hits += int(ours.any(axis=1).sum())
    assert 100 < hits < 700, hits  # both outcomes among the 800 candidates


def test_after_a_drive_the_memory_differs_from_the_camera_only_where_it_remembers():
    """(c) After a 1 m drive the memory also holds what came nearer than the min range or left
    the view. On every candidate whose first collision differs from the camera-only check's, the
    memory's is the exact world check's, to one pose (0.1 s)."""
    rng = np.random.default_rng(7)
    differ = same = 0
    for i in range(6):
        solids = mixed_scene(rng, i)
        mem = memory()
        depth, pose = look(mem, scene(solids), [(0.1 * k, 0.0, 0.0) for k in range(11)])
        candidates = fan(pose)
        ours, theirs = mem.first_collision(candidates), camera_only(depth, pose).first_collision(candidates)
        exact = world_first(candidates, solids)
        moved = ours != theirs
        assert np.all(np.abs(ours[moved] - exact[moved]) <= 1), np.c_[ours, theirs, exact][moved]
        differ += int(moved.sum())
        same += int((~moved).sum())
    assert differ > 10 and same > 900, (differ, same)  # the memory changed some answers, not most


RATES = np.linspace(-1.5, 1.5, 31)
"""Turn rates of the arcs, rad/s (speed 0.3 m/s, 10 s): index 15 drives straight."""
LEFT_BEHIND = {
    # A can ahead; the robot turns left on the spot until it is 1.3 rad off to the right. The
    # turns into it meet the face the images showed: the memory stops them where the world does.
    "turned away": (can(1.3, 0.0), [(0.0, 0.0, h) for h in np.linspace(0.0, 1.3, 5)], -1, (1, 1)),
    # A can ahead on the left; the robot drives past until it is beside it, behind the view. A
    # tight turn behind it meets its far side, which no image showed: the memory stops it up to
    # 0.7 s later, where it reaches the faces that were seen; a gentle one passes behind what was
    # seen from the axis (PiPS counts hidden space as occupied) and is stopped earlier.
    "drove past": (can(1.0, 0.55), [(0.1 * k, 0.0, 0.0) for k in range(13)], 1, (8, 100)),
}
"""Scenes where an object ends out of view: (solids, the poses looked from, the sign of the turn
rates towards the object, how many poses (0.1 s) later and earlier than the world check the
memory may stop a trajectory)."""


@pytest.mark.parametrize("case", sorted(LEFT_BEHIND))
def test_an_object_that_left_the_view_still_blocks_a_turn_towards_it(case):
    """(a) The camera-only check sees nothing on the turns into the object; the memory stops
    every one that the world check stops."""
    solids, poses, towards, (late, early) = LEFT_BEHIND[case]
    mem = memory()
    depth, pose = look(mem, scene(solids), poses)
    candidates = arcs(pose, 0.3, RATES)
    exact = world_first(candidates, solids)
    blocked = exact < candidates.shape[1]
    assert blocked.sum() >= 3 and np.all(np.sign(RATES[blocked]) == towards)
    assert np.all(camera_only(depth, pose).first_collision(candidates)[blocked] == candidates.shape[1])
    ours = mem.first_collision(candidates)
    assert np.all(ours[blocked] < candidates.shape[1])
    assert np.all(ours[blocked] - exact[blocked] <= late), np.c_[ours, exact][blocked]
    assert np.all(exact[blocked] - ours[blocked] <= early), np.c_[ours, exact][blocked]


@pytest.mark.parametrize("case", sorted(LEFT_BEHIND))
def test_a_free_turn_stays_free(case):
    """(b) The turns away from the object and the straight line are free in the world, and
    the memory of the object does not block them."""
    solids, poses, towards, _ = LEFT_BEHIND[case]
    mem = memory()
    _, pose = look(mem, scene(solids), poses)
    away = np.sign(RATES) != towards
    candidates = arcs(pose, 0.3, RATES[away])
    assert np.all(world_first(candidates, solids) == candidates.shape[1])
    assert np.all(mem.first_collision(candidates) == candidates.shape[1])
    assert mem.points.shape[0] > 100  # the object is remembered all the same


NEAR = {
    # A box face, wider and taller than the view: at the end the image shows nothing at all.
    "box": box(1.5, 0.0, 1.0, 1.2, 1.0),
    # A table top's front edge (0.38 to 0.42 m up, inside the view): the image shows only the
    # top's underside, where it is farther than the min range, so PiPS stops late on it.
    "table": table(1.4, 0.0, 0.8, 1.4, 0.42),
}


@pytest.mark.parametrize("case", sorted(NEAR))
def test_an_object_nearer_than_the_min_range_still_blocks(case):
    """(a) Driving up to an object until its face is nearer than the camera's 0.4 m min range,
    2 poses (0.06 m) before contact: the camera-only check stops every candidate late or never,
    the memory at the exact world check's pose, give or take one."""
    solids = NEAR[case]
    mem = memory()
    depth, pose = look(mem, scene(solids), [(0.05 * k, 0.0, 0.0) for k in range(16)])
    assert case != "box" or np.isnan(depth).all()
    candidates = arcs(pose, 0.3, RATES)
    exact = world_first(candidates, solids)
    assert np.all(exact == 2)
    assert np.all(camera_only(depth, pose).first_collision(candidates) >= 4)
    ours = mem.first_collision(candidates)
    assert np.all(np.abs(ours - exact) <= 1), np.c_[ours, exact]


def test_an_object_removed_from_the_scene_vanishes_once_seen_gone():
    """(d) A can taken away while the robot looks elsewhere is still remembered; the first image
    that shows the space behind it empty forgets it, and keeps the can that is still there."""
    gone, stays = can(1.5, 0.0), can(2.2, -0.9)
    at_gone, at_stays = np.array([[[1.5, 0.0, 0.0]]]), np.array([[[2.2, -0.9, 0.0]]])
    renderer = scene(np.concatenate([gone, stays]))
    mem = memory()
    look(mem, renderer, [(0.0, 0.0, 0.0)])
    assert mem.collides(at_gone).all() and mem.collides(at_stays).all()
    renderer.place(stays)
    look(mem, renderer, [(0.0, 0.0, 1.6)], t0=1.0)  # looking away: nothing contradicts it
    assert mem.collides(at_gone).all() and mem.collides(at_stays).all()
    depth, pose = look(mem, renderer, [(0.0, 0.0, 0.0)], t0=2.0)
    assert not mem.collides(at_gone).any() and mem.collides(at_stays).all()
    assert not WORLD.check(at_gone, stays).any()
    line = arcs(pose, 0.3, [0.0])  # straight through where the can stood: free to the world too
    free = line.shape[1]
    assert mem.first_collision(line)[0] == camera_only(depth, pose).first_collision(line)[0] == free
    assert world_first(line, stays)[0] == free


def test_points_unseen_for_max_age_are_forgotten():
    """(e) A can behind the robot is remembered until max_age seconds after it was last seen."""
    cfg = EgocylindricalConfig()
    renderer, at_can = scene(can(1.3, 0.0)), np.array([[[1.3, 0.0, 0.0]]])
    mem = memory()
    look(mem, renderer, [(0.0, 0.0, 0.0)], t0=5.0)
    for t, remembered in ((6.0, True), (5.0 + cfg.max_age - 0.5, True), (5.0 + cfg.max_age + 0.5, False)):
        look(mem, renderer, [(0.0, 0.0, math.pi)], t0=t)
        assert mem.collides(at_can).all() == remembered, t
    look(mem, renderer, [(0.0, 0.0, 0.0)], t0=100.0)
    assert mem.collides(at_can).all()  # seen again


def test_points_seen_again_are_kept_max_age_after_the_last_look():
    """(e) Points the images keep confirming are stamped again: after a 20 s approach to a can
    and a turn away, all of it lasts until max_age after the last look at it, then goes."""
    renderer, at_can = scene(can(2.0, 0.0)), np.array([[[2.0, 0.0, 0.0]]])
    mem = memory(max_age=10.0)
    look(mem, renderer, [(0.025 * k, 0.0, 0.0) for k in range(20)], dt=1.0)  # t = 0 .. 19 s
    look(mem, renderer, [(0.5, 0.0, math.pi)], t0=20.0)
    kept = mem.points.shape[0]
    assert kept > 500 and mem.points[:, 3].min() == 19.0  # the last look at it
    look(mem, renderer, [(0.5, 0.0, math.pi)], t0=28.5)
    assert mem.points.shape[0] == kept and mem.collides(at_can).all()
    look(mem, renderer, [(0.5, 0.0, math.pi)], t0=29.5)
    assert mem.points.shape[0] == 0 and not mem.collides(at_can).any()


@pytest.mark.parametrize("max_distance, remembered", [(2.0, False), (5.0, True)])
def test_points_beyond_max_distance_are_forgotten(max_distance, remembered):
    """(e) Driving away from a can: its visible face, about 2.2 m from the cylinder's axis at the
    end, is forgotten with max_distance 2 m and kept with 5 m."""
    renderer, at_can = scene(can(1.5, 0.0)), np.array([[[1.5, 0.0, 0.0]]])
    mem = memory(max_distance=max_distance)
    look(mem, renderer, [(0.0, 0.0, 0.0)] + [(-0.25 * k, 0.0, math.pi) for k in range(3)])
    assert mem.collides(at_can).all()  # 1.7 m away: kept by both
    look(mem, renderer, [(-0.25 * k, 0.0, math.pi) for k in range(3, 5)], t0=1.0)
    assert mem.collides(at_can).all() == remembered
    rho = np.hypot(mem.points[:, 0] - mem.centre[0], mem.points[:, 1] - mem.centre[1])
    assert np.all(rho <= max_distance)


def test_clear_forgets_everything_until_the_next_image():
    renderer, at_can = scene(can(1.3, 0.0)), np.array([[[1.3, 0.0, 0.0]]])
    mem = memory()
    look(mem, renderer, [(0.0, 0.0, 0.0)])
    assert mem.collides(at_can).all()
    mem.clear()
    assert mem.points.shape[0] == 0 and not mem.collides(at_can).any()
    look(mem, renderer, [(0.0, 0.0, 0.0)])
    assert mem.collides(at_can).all()


def _hull_reference(poses: np.ndarray, points: np.ndarray, centre: np.ndarray, robot_xy: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(P,) collides and (P,) ambiguous for poses (P, 2) against stored points (K, 3), written
    from the rule's geometry alone: a point X hides the checked solid at a pose when the half-line
    from the axis' centre C through X, beyond X (C + s (X - C), s >= 1), meets the solid (the disc
    of the checked radius about the pose, from floor_tolerance to height). Poses within
    min_check_x of the robot are free."""
    d = points - centre  # (K, 3)
    collides = np.zeros(len(poses), bool)
    ambiguous = np.zeros(len(poses), bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        # The band: C lies inside it, so it holds s from 0 up to where z leaves it.
        band_end = np.where(d[:, 2] > 0, (ROBOT.height - centre[2]) / d[:, 2],
                            np.where(d[:, 2] < 0, (ROBOT.floor_tolerance - centre[2]) / d[:, 2], np.inf))
        for chunk in np.array_split(np.arange(len(poses)), 20):
            g = centre[:2] - poses[chunk, None, :]  # (p, 1, 2)
            a = (d[:, :2] ** 2).sum(-1)
            b = 2.0 * (d[None, :, :2] * g).sum(-1)
            c = (g ** 2).sum(-1) - RADIUS ** 2
            disc = b * b - 4 * a * c
            root = np.sqrt(np.maximum(disc, 0.0))
            lo = np.maximum((-b - root) / (2 * a), 1.0)
            hi = np.minimum((-b + root) / (2 * a), band_end)
            gap = np.where(disc >= 0, hi - lo, -np.inf)
            collides[chunk] = (gap > 1e-9).any(-1)
            ambiguous[chunk] = (np.abs(gap) <= 1e-9).any(-1) | (np.abs(disc) < 1e-12).any(-1)
    home = np.hypot(*(poses - robot_xy).T) <= LABELS.min_check_x
    return collides & ~home, ambiguous & ~home


def test_the_compiled_check_equals_a_brute_force_projection():
    """Every pose against every stored point, after looks all around a cluttered scene: the
    column pruning, the sparse table and the range buckets change the cost, never an answer."""
    rng = np.random.default_rng(3)
    # Objects ahead, objects behind, and a can 3 cm ahead of the robot's checked solid at the end
    # (nearer than the min range there): poses about the robot meet it with the axis inside them.
    solids = np.concatenate([mixed_scene(rng, 0), mixed_scene(rng, 3) * [1, -1, 1, 1, 1, 1, 1, -1],
                             can(0.5 + 0.457 * math.cos(0.3), 0.25 + 0.457 * math.sin(0.3))])
    mem = memory()
    turn = [(0.0, 0.0, h) for h in np.linspace(0.0, 2 * math.pi, 9)[:-1]]
    look(mem, scene(solids), turn + [(0.1 * k, 0.05 * k, 0.3) for k in range(6)])
    assert np.isnan(mem.depth).all(axis=0).any()  # the near can blinds columns of the last image
    assert mem.points.shape[0] > 3000
    n = 1200
    poses = np.column_stack([rng.uniform(-5.0, 5.0, n), rng.uniform(-5.0, 5.0, n), rng.uniform(-3, 3, n)])
    poses[:300, :2] = mem.pose[:2] + rng.uniform(-0.3, 0.3, (300, 2))  # around the robot and the axis
    ours = mem.collides(poses.reshape(12, 100, 3)).ravel()
    theirs, ambiguous = _hull_reference(poses[:, :2], mem.points[:, :3], mem.centre, np.array(mem.pose[:2]))
    assert ambiguous.sum() <= 3
    decided = ~ambiguous
    assert np.array_equal(ours[decided], theirs[decided]), poses[decided][ours[decided] != theirs[decided]]
    assert 150 < theirs.sum() < n - 300 and 30 < theirs[:300].sum() < 270  # plenty of both outcomes


def test_stored_points_lie_on_the_solids_and_fill_one_cell_each():
    """After looks from several poses, every stored point is a return on a can's side inside the
    checked band (the world-frame arithmetic, closed form), and the range image holds one cell per
    point at its horizontal range from the newest axis."""
    rng = np.random.default_rng(4)
    centres = np.column_stack([rng.uniform(0.8, 3.5, 6), rng.uniform(-1.5, 1.5, 6)])
    solids = np.concatenate([can(x, y) for x, y in centres])
    mem = memory()
    look(mem, scene(solids), [(0.0, 0.0, 0.0), (0.3, 0.1, 0.4), (0.5, -0.2, -0.6), (0.6, 0.0, 2.5)])
    points = mem.points
    off_surface = np.min(np.abs(np.hypot(points[:, None, 0] - centres[:, 0], points[:, None, 1] - centres[:, 1])
                                - 0.229), axis=1)
    assert points.shape[0] > 1000 and off_surface.max() < 1e-5
    assert np.all((points[:, 2] > ROBOT.floor_tolerance) & (points[:, 2] < ROBOT.height))
    image = mem.range_image()
    assert image.shape == (mem.cfg.height, mem.cfg.width) and np.isfinite(image).sum() == points.shape[0]
    rho = np.hypot(points[:, 0] - mem.centre[0], points[:, 1] - mem.centre[1])
    assert np.allclose(np.sort(image[np.isfinite(image)]), np.sort(rho.astype(np.float32)))


def test_each_cell_keeps_its_nearest_point():
    """The range image's rule, on points placed by hand about a centre at the camera's height:
    three on one ray keep the nearest, two equal ones keep the first given, one beyond
    max_distance goes, one in another column stays; the survivors come by column then range."""
    centre = np.array([0.3, -0.2, CAMERA.mount_z])
    ray = [[0.3 + r, -0.2, CAMERA.mount_z, float(i)] for i, r in enumerate((2.0, 1.0, 3.0))]
    twins = [[0.3, 0.8, 0.25, 3.0], [0.3, 0.8, 0.25, 4.0]]
    points = np.array(ray + twins + [[0.3, -6.0, 0.3, 5.0], [-1.0, -0.2, 0.4, 6.0], [-3.0, -0.2, 0.1, 7.0]])
    mem = memory()
    kept, start, rays, colmin = store_points(points, centre, 5.0, mem.tan_half, mem.cfg.height, mem.band, mem.owner)
    assert sorted(kept[:, 3].tolist()) == [1.0, 3.0, 6.0, 7.0]
    behind = kept[kept[:, 0] < 0.3]  # azimuth pi: one column, two rows, the nearer first
    assert behind[:, 3].tolist() == [6.0, 7.0] and np.allclose(rays[kept[:, 0] < 0.3, 0], [1.3, 3.3])
    assert np.allclose(np.sort(colmin[np.isfinite(colmin)]), [1.0, 1.0, 1.3]) and start[-1] == 4
    assert np.all(mem.owner == -1)  # the scratch is left clean


def test_shapes_follow_the_perception_knowledge():
    rng = np.random.default_rng(5)
    mem = memory()
    look(mem, scene(mixed_scene(rng, 1)), [(0.0, 0.0, 0.0)])
    candidates = fan((0.0, 0.0, 0.0), n=12)
    grid = mem.collides(candidates.reshape(3, 4, 100, 3))
    assert grid.shape == (3, 4, 100) and np.array_equal(grid.reshape(12, 100), mem.collides(candidates))
    assert mem.collides(candidates[0]).shape == (100,)
    assert mem.first_collision(candidates).shape == (12,) and mem.kind == "perception"
    assert memory().first_collision(candidates).tolist() == [100] * 12  # nothing seen: free


def test_the_fast_azimuth_is_within_its_bound():
    rng = np.random.default_rng(6)
    xy = np.concatenate([rng.normal(size=(20000, 2)) * rng.uniform(1e-3, 10, (20000, 1)),
                         [[1, 0], [0, 1], [-1, 0], [0, -1], [1, 1], [-1, -1], [-1, 1e-12], [-1, -1e-12], [3, -3]]])
    ours = np.array([azimuth(y, x) for x, y in xy])
    assert np.abs(ours - np.arctan2(xy[:, 1], xy[:, 0])).max() < AZIMUTH_ERROR / 10
    assert np.all(np.abs(ours) <= math.pi)
