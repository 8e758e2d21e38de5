import mujoco
import numpy as np
import pytest

from depthnav.collision import PerceptionChecker, WorldChecker, checked_radius
from depthnav.config import CameraConfig, LabelConfig, RobotConfig, TrajectoryConfig
from depthnav.labels import label_from_collisions
from depthnav.sensor import RaycastDepthRenderer
from depthnav.trajectory import trajectory_poses

ROBOT, CAMERA, LABELS = RobotConfig(), CameraConfig(), LabelConfig()
POSES = trajectory_poses(TrajectoryConfig(), ROBOT)
CAN = 0.229


def _mujoco_reference(obstacles: np.ndarray) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The checked solid as a free body among the cans, for MuJoCo's collision engine (a mocap
    body would count as static, and MuJoCo never collides two static bodies)."""
    radius, bottom, top = checked_radius(ROBOT), ROBOT.floor_tolerance, ROBOT.height
    cans = "".join(f'<geom type="cylinder" size="{r} {h / 2}" pos="{x} {y} {h / 2}"/>'
                   for x, y, r, h in obstacles)
    xml = f"""<mujoco><worldbody>{cans}
      <body name="robot"><freejoint/><geom type="cylinder" size="{radius} {(top - bottom) / 2}"
        pos="0 0 {(top + bottom) / 2}" margin="0"/></body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    return model, mujoco.MjData(model)


def test_world_checker_agrees_with_mujoco_collision_engine():
    rng = np.random.default_rng(1)
    obstacles = np.array([[2.0, 0.3, CAN, 0.737], [3.0, -0.8, 0.3, 0.5], [4.0, 0.6, 0.2, 0.02]])
    model, data = _mujoco_reference(obstacles)
    poses = np.column_stack([rng.uniform(1.0, 4.5, 4000), rng.uniform(-1.5, 1.5, 4000),
                             rng.uniform(-np.pi, np.pi, 4000)])
    ours = WorldChecker(ROBOT).check(poses, obstacles)
    gaps = np.min(np.hypot(poses[:, None, 0] - obstacles[:, 0], poses[:, None, 1] - obstacles[:, 1])
                  - obstacles[:, 2] - checked_radius(ROBOT), axis=1)
    compared = 0
    for pose, mine, gap in zip(poses, ours, gaps):
        if abs(gap) < 2e-3:
            continue  # MuJoCo's convex solver is approximate right at contact
        data.qpos[:7] = (pose[0], pose[1], 0.0, np.cos(pose[2] / 2), 0, 0, np.sin(pose[2] / 2))
        mujoco.mj_forward(model, data)
        theirs = any(data.contact[i].dist < 0 for i in range(data.ncon))
        assert mine == theirs, (pose, gap)
        compared += 1
    assert compared > 3900 and ours.sum() > 300  # plenty of both outcomes were compared


def test_short_obstacles_pass_under_the_checked_solid():
    low = np.array([[1.0, 0.0, 0.5, ROBOT.floor_tolerance * 0.5]])
    assert not WorldChecker(ROBOT).check(np.array([[1.0, 0.0, 0.0]]), low).any()


def test_can_dead_ahead_stops_both_checkers_where_hand_computation_says():
    obstacles = np.array([[2.0, 0.0, CAN, 0.737]])
    depth = RaycastDepthRenderer(ROBOT, CAMERA, 1).render(obstacles)
    perception = PerceptionChecker(POSES, ROBOT, CAMERA, LABELS).check(depth)
    world = WorldChecker(ROBOT).check(POSES, obstacles)
    limit = 2.0 - CAN - checked_radius(ROBOT)  # 1.573 m: the body origin's last free x
    for collides in (perception, world):
        labels = label_from_collisions(collides, POSES)
        straight = labels.last_free_pose[25]
        assert straight[0] <= limit and straight[0] > limit - 0.06  # within one 0.05 m pose step
        assert labels.distance[25] == pytest.approx(np.hypot(*straight[:2]))
    # The outermost angles pass the can.
    assert not world[0].any() and not world[-1].any()
    assert not perception[0].any() and not perception[-1].any()


def test_unknown_pixels_are_free():
    checker = PerceptionChecker(POSES, ROBOT, CAMERA, LABELS)
    assert not checker.check(np.full((120, 140), np.nan, np.float32)).any()
    wall = np.full((120, 140), np.nan, np.float32)
    wall[:, :10] = 0.5  # something near, but only in columns the straight trajectory never covers
    assert not checker.check(wall)[25].any()
    assert checker.check(wall)[-1].any()  # the leftmost angle heads into it


def _far_end_of_solid(pose: np.ndarray) -> np.ndarray:
    """(height, width) z-depth where each pixel's ray leaves the checked solid at ``pose``, NaN
    where the ray's stretch inside it is empty. Written from the intrinsics alone; the solid is
    round, so the heading does not enter."""
    v, u = np.mgrid[0:CAMERA.height, 0:CAMERA.width].astype(np.float64)
    dy = -(u - CAMERA.cx) / CAMERA.fx  # ray (1, dy, dz) from the optical centre: s is z-depth
    dz = -(v - CAMERA.cy) / CAMERA.fy
    # Circle |(mount_x + s - px, s dy - py)| = R: a s^2 + b s + c = 0.
    ox, oy = CAMERA.mount_x - pose[0], -pose[1]
    radius = ROBOT.radius + ROBOT.safety_expansion
    a = 1.0 + dy * dy
    b = 2.0 * (ox + dy * oy)
    c = ox * ox + oy * oy - radius * radius
    disc = b * b - 4.0 * a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    circle_in = np.where(disc > 0, (-b - root) / (2.0 * a), np.inf)
    circle_out = np.where(disc > 0, (-b + root) / (2.0 * a), -np.inf)
    # Slab floor_tolerance <= mount_z + s dz <= height.
    with np.errstate(divide="ignore", invalid="ignore"):
        to_bottom = (ROBOT.floor_tolerance - CAMERA.mount_z) / dz
        to_top = (ROBOT.height - CAMERA.mount_z) / dz
    inside = ROBOT.floor_tolerance <= CAMERA.mount_z <= ROBOT.height
    flat = dz == 0
    slab_in = np.where(flat, -np.inf if inside else np.inf, np.minimum(to_bottom, to_top))
    slab_out = np.where(flat, np.inf if inside else -np.inf, np.maximum(to_bottom, to_top))
    lo = np.maximum(np.maximum(circle_in, slab_in), 0.0)
    hi = np.minimum(circle_out, slab_out)
    return np.where(lo < hi, hi, np.nan)


def test_fast_perception_check_equals_brute_force_projection():
    rng = np.random.default_rng(5)
    n = 160
    x = np.concatenate([rng.uniform(-0.4, LABELS.min_check_x, 20),  # never checked
                        rng.uniform(LABELS.min_check_x, 0.12, 20),  # the optical centre inside the circle
                        rng.uniform(0.12, 1.5, 60), rng.uniform(1.5, 5.0, 60)])
    poses = np.column_stack([x, rng.uniform(-1.5, 1.5, n), rng.uniform(-np.pi, np.pi, n)])
    poses[::4, 2] = 0.0
    poses[0, 0] = LABELS.min_check_x  # the boundary itself is not checked
    checker = PerceptionChecker(poses, ROBOT, CAMERA, LABELS)
    far = np.stack([_far_end_of_solid(p) for p in poses])  # (n, H, W)
    checked = poses[:, 0] > LABELS.min_check_x
    renderer = RaycastDepthRenderer(ROBOT, CAMERA, 3)
    tie = 1e-5  # float32 depths: a pixel this close to the far end may round either way
    hits = free = ambiguous = skipped_hits = 0
    for i in range(12):
        if i < 8:  # cans, some shorter than the robot or than the floor tolerance
            heights = rng.choice([0.02, 0.1, 0.737], 3)
            obstacles = np.column_stack([rng.uniform(1, 4, 3), rng.uniform(-1.5, 1.5, 3), np.full(3, CAN), heights])
            depth = renderer.render(obstacles).astype(np.float64)
        else:  # a few scattered returns anywhere in the image (reaches the solid's top too)
            depth = np.full((CAMERA.height, CAMERA.width), np.nan)
            depth.flat[rng.choice(depth.size, 40, replace=False)] = rng.uniform(0.05, 5.0, 40)
        fast = checker.check(depth)
        with np.errstate(invalid="ignore"):  # NaN (no return, or an empty stretch) never collides
            sure = checked & np.any(depth < far - tie, axis=(1, 2))
            maybe = checked & np.any(depth < far + tie, axis=(1, 2))
            skipped_hits += int(np.any(depth[None] < far[~checked], axis=(1, 2)).sum())
        assert not fast[~checked].any()
        decided = sure == maybe
        assert np.array_equal(fast[decided], sure[decided]), poses[decided][fast[decided] != sure[decided]]
        ambiguous += int((~decided).sum())
        hits += int((decided & sure).sum())
        free += int((decided & checked & ~sure).sum())
    assert ambiguous <= 3
    assert hits > 150 and free > 500, (hits, free)  # plenty of both outcomes among checked poses
    assert skipped_hits > 0  # and the min_check_x rule changed some outcomes


@pytest.mark.parametrize("kind", ["gl", "raycast"])
def test_the_floor_alone_never_collides(kind):
    from depthnav.sensor import make_renderer

    depth = make_renderer(kind, ROBOT, CAMERA, 0).render(np.zeros((0, 4)))
    assert np.isfinite(depth).sum() > 5000  # the floor is in view...
    assert not PerceptionChecker(POSES, ROBOT, CAMERA, LABELS).check(depth).any()  # ...and free


def test_first_collisions_stop_each_trajectory_at_the_full_checks_first_hit():
    """The planners' one-pass check (each trajectory stopped at its first hit) must give the
    labels the full check gives, over candidates from moving starts in cluttered scenes."""
    from depthnav.labels import first_collision
    from depthnav.trajectory import initial_state, integrate

    rng = np.random.default_rng(11)
    cfg = TrajectoryConfig(integration_dt=0.05)
    state0 = initial_state(cfg, 30)
    state0[:, 3], state0[:, 4] = rng.uniform(0, ROBOT.max_speed, 30), rng.uniform(-1, 1, 30)
    poses = integrate(cfg, ROBOT, rng.uniform(-0.4, 0.4, 30), state0)[..., :3]
    checker = PerceptionChecker(poses, ROBOT, CAMERA, LABELS)
    renderer = RaycastDepthRenderer(ROBOT, CAMERA, 5)
    stopped = free = 0
    for _ in range(10):
        obstacles = np.column_stack([rng.uniform(0.8, 4, 5), rng.uniform(-1.5, 1.5, 5), np.full(5, CAN),
                                     np.full(5, 0.737)])
        depth = renderer.render(obstacles)
        full = checker.check(depth)
        first = checker.first_collisions(depth)
        assert np.array_equal(first, first_collision(full))
        marked = checker.check(depth, first_only=True)
        assert np.array_equal(marked.sum(axis=1), full.any(axis=1).astype(int))  # one mark, at most
        stopped += int((first < poses.shape[1]).sum())
        free += int((first == poses.shape[1]).sum())
    assert stopped > 50 and free > 20, (stopped, free)
