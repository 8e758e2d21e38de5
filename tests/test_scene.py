import numpy as np
import pytest

from depthnav.config import CameraConfig, RobotConfig, SceneConfig
from depthnav.errors import DepthnavError
from depthnav.scene import build_model, place_obstacles, sample_obstacles
from depthnav.sensor import GLDepthRenderer


def test_cans_stay_in_the_region_apart_and_clear_of_the_robot():
    cfg, robot = SceneConfig(n_cans=6, min_spacing=0.3), RobotConfig()
    rng = np.random.default_rng(3)
    for _ in range(200):
        obs = sample_obstacles(cfg, robot, rng)
        assert obs.shape == (6, 4)
        assert np.all((obs[:, 0] >= 1) & (obs[:, 0] <= 5) & (obs[:, 1] >= -3) & (obs[:, 1] <= 3))
        gaps = np.hypot(*(obs[:, None, :2] - obs[None, :, :2]).transpose(2, 0, 1)) \
            - obs[:, None, 2] - obs[None, :, 2]
        assert np.all(gaps[~np.eye(6, dtype=bool)] >= 0.3)
        assert np.all(np.hypot(obs[:, 0], obs[:, 1]) - obs[:, 2] >= robot.radius + robot.safety_expansion)


def test_same_generator_state_same_scene():
    cfg, robot = SceneConfig(can_radius=(0.1, 0.4)), RobotConfig()
    a = sample_obstacles(cfg, robot, np.random.default_rng(7))
    b = sample_obstacles(cfg, robot, np.random.default_rng(7))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, sample_obstacles(cfg, robot, np.random.default_rng(8)))


def test_more_cans_than_fit_is_a_clear_error():
    cfg = SceneConfig(n_cans=40, x_range=(1.0, 2.0), y_range=(-0.5, 0.5), max_attempts=500)
    with pytest.raises(DepthnavError, match="cannot place scene.n_cans=40"):
        sample_obstacles(cfg, RobotConfig(), np.random.default_rng(0))


def test_moving_cans_renders_exactly_like_a_freshly_built_model():
    import mujoco

    from depthnav.scene import ROBOT_GROUP
    from depthnav.sensor import apply_range

    robot, camera = RobotConfig(), CameraConfig()
    obstacles = np.array([[2.0, 0.3, 0.229, 0.737], [3.5, -1.0, 0.3, 0.5], [1.5, 1.2, 0.2, 0.9]])
    moved = GLDepthRenderer(robot, camera, 3)
    moved.render(np.array([[4.0, 2.0, 0.25, 0.6]] * 3))  # something else first
    a = moved.render(obstacles)
    # The reference renders the MJCF of this scene as compiled, never touched by place_obstacles.
    model = build_model(obstacles, robot, camera)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    option = mujoco.MjvOption()
    option.geomgroup[ROBOT_GROUP] = 0
    with mujoco.Renderer(model, camera.height, camera.width) as renderer:
        renderer.enable_depth_rendering()
        renderer.update_scene(data, camera="depth", scene_option=option)
        b = apply_range(renderer.render(), camera)
    assert np.isfinite(b).sum() > 3000 and np.array_equal(np.isnan(a), np.isnan(b))
    assert np.nanmax(np.abs(a - b)) == 0.0
    # Ray casting needs the bounding volumes that place_obstacles updates.
    other = build_model(np.zeros((3, 4)) + [9.0, 0.0, 0.1, 0.2], robot, camera)
    place_obstacles(other, obstacles)
    assert np.allclose(model.geom_aabb, other.geom_aabb) and np.allclose(model.geom_rbound, other.geom_rbound)
