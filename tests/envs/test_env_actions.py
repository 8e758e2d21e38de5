"""Both action spaces on worlds whose outcome can be worked out by hand: a wall dead ahead, an
empty forest, a command held from rest; and the reward and termination of each outcome."""

import numpy as np
import gymnasium
import pytest
import yaml

import depthnav.envs  # noqa: F401
from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.navigate.knowledge import make_knowledge
from depthnav.navigate.local import make_planner
from depthnav.trajectory import departure_angles

ROBOT = GenerateConfig().robot
STRAIGHT = 25
"""The middle of the 51 departure angles: 0 rad."""


def wall_world(tmp_path, gap: float = 0.08):
    """A 6 x 4 m room, the robot at (0.5, 2) heading +x, a 3 m wide wall whose face stands
    ``gap`` metres beyond the robot's footprint: nearer than the camera's 0.4 m minimum range all
    the way, so no look shows it and the first plan drives into it."""
    face = 0.5 + ROBOT.radius + gap
    world = {"bounds": {"x": [0, 6], "y": [0, 4]}, "direct": True,
             "objects": [{"kind": "box", "x": face + 0.1, "y": 2.0, "length": 0.2, "width": 3.0, "height": 0.8}],
             "episodes": [{"start": [0.5, 2.0, 0.0], "goal": [5.0, 2.0]}]}
    path = tmp_path / "wall.yaml"
    path.write_text(yaml.safe_dump(world))
    return path, face


def test_the_straight_action_into_a_wall_collides_terminates_and_is_penalised(tmp_path):
    path, face = wall_world(tmp_path)
    env = gymnasium.make("depthnav/World-v0", world=str(path))
    try:
        obs, info = env.reset(seed=0)
        assert not info["expert_free"].any()  # every angle meets the 3 m wall within a metre
        checked = ROBOT.radius + ROBOT.safety_expansion
        assert 0 < info["expert_distance"][STRAIGHT] <= face - checked - 0.5 + 1e-9
        obs, reward, terminated, truncated, info = env.step(STRAIGHT)
        x = info["pose"][0]
        assert (info["outcome"], terminated, truncated) == ("COLLISION", True, False)
        assert face - ROBOT.radius < x < face - ROBOT.radius + 0.02  # the first pose whose footprint touches it
        assert reward == pytest.approx((x - 0.5) - 10.0)  # metres gained, less the collision penalty
        assert info["replannings"] == 1  # the first plan, never replanned
        assert obs in env.observation_space
    finally:
        env.close()


def test_driving_straight_through_an_empty_forest_succeeds_with_the_bonus():
    env = gymnasium.make("depthnav/Forest-v0", barrels=0)
    try:
        _, info = env.reset(seed=0)
        total, done, steps = 0.0, False, 0
        while not done:
            _, reward, terminated, truncated, info = env.step(STRAIGHT)
            total, done, steps = total + reward, terminated or truncated, steps + 1
        assert (info["outcome"], terminated, truncated) == ("SUCCEEDED", True, False)
        assert info["to_go"] <= NavigateConfig().goal_tolerance
        assert total == pytest.approx(8.0 - info["to_go"] + 10.0)
        assert info["replannings"] == steps and info["trajectories_checked"] == 0
    finally:
        env.close()


def test_an_angle_is_the_learned_planners_trajectory_followed_to_the_next_replanning():
    env = gymnasium.make("depthnav/Forest-v0", barrels=0)
    try:
        env.reset(seed=0)
        _, _, _, _, info = env.step(10)
        nav, embodiment = NavigateConfig(), GenerateConfig()
        planner = make_planner("exhaustive", nav.planner, embodiment,
                               make_knowledge("perception", embodiment, nav.forest.bounds, nav.planner.costmap), (8, 0))
        poses, _ = planner.candidates(departure_angles(embodiment.trajectory)[[10]], (0.0, 0.0, 0.0), 0.0, 0.0)
        at = round(nav.planner.perception_fraction * (poses.shape[1] - 1))  # replanned at 60 % of it
        assert np.array_equal(info["pose"], poses[0, at])
        assert info["time"] == pytest.approx(at * embodiment.trajectory.pose_dt)
    finally:
        env.close()


def test_a_velocity_command_is_reached_under_the_acceleration_limit_and_held():
    env = gymnasium.make("depthnav/Forest-v0", barrels=0, action="velocity")
    try:
        env.reset(seed=0)
        obs, reward, terminated, truncated, info = env.step(np.array([ROBOT.max_speed, 0.0], np.float32))
        dt = GenerateConfig().trajectory.pose_dt
        speeds = np.minimum(ROBOT.max_accel * dt * np.arange(1, 61), ROBOT.max_speed)  # 60 poses: 60 % of 100
        x = float(np.sum(speeds * dt))
        np.testing.assert_allclose(info["pose"], [x, 0.0, 0.0], atol=1e-9)
        np.testing.assert_allclose(obs["velocity"], [ROBOT.max_speed, 0.0], atol=1e-6)
        np.testing.assert_allclose(obs["goal"], [8.0 - x, 0.0], atol=1e-5)
        assert reward == pytest.approx(x) and not (terminated or truncated)
    finally:
        env.close()


def test_standing_still_is_stuck_and_truncates_without_reward():
    env = gymnasium.make("depthnav/Forest-v0", barrels=0, action="velocity")
    try:
        env.reset(seed=0)
        _, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        assert (info["outcome"], terminated, truncated, reward) == ("STUCK", False, True, 0.0)
        assert info["time"] == pytest.approx(NavigateConfig().stuck_time)
    finally:
        env.close()
