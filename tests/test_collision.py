import mujoco
import numpy as np
import pytest

from depthnav.collision import PerceptionChecker, WorldChecker, checked_radius, hallucinated_far_depth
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


def test_fast_perception_check_equals_brute_force_projection():
    rng = np.random.default_rng(5)
    renderer = RaycastDepthRenderer(ROBOT, CAMERA, 3)
    poses = np.column_stack([rng.uniform(0.1, 4.0, 60), rng.uniform(-1.5, 1.5, 60), np.zeros(60)])
    checker = PerceptionChecker(poses, ROBOT, CAMERA, LABELS)
    hallucinated = [hallucinated_far_depth(tuple(p), ROBOT, CAMERA) for p in poses]
    outcomes = []
    for _ in range(8):
        obstacles = np.column_stack([rng.uniform(1, 4, 3), rng.uniform(-1.5, 1.5, 3), np.full(3, CAN), np.full(3, 0.737)])
        depth = renderer.render(obstacles)
        fast = checker.check(depth)
        for i, robot in enumerate(hallucinated):
            slow = bool(np.any(depth < robot))  # NaN compares False
            assert fast[i] == slow, (poses[i], obstacles)
            outcomes.append(slow)
    assert 0 < sum(outcomes) < len(outcomes)


@pytest.mark.parametrize("kind", ["gl", "raycast"])
def test_the_floor_alone_never_collides(kind):
    from depthnav.sensor import make_renderer

    depth = make_renderer(kind, ROBOT, CAMERA, 0).render(np.zeros((0, 4)))
    assert np.isfinite(depth).sum() > 5000  # the floor is in view...
    assert not PerceptionChecker(POSES, ROBOT, CAMERA, LABELS).check(depth).any()  # ...and free
