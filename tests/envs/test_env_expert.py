"""The expert's labels in ``info`` against a brute-force world check written here: the family
rolled out from the state's (v, w), moved into the world by hand, and every pose tested against
the forest's barrels (circles) and walls (rectangles) with plain numpy distances."""

import math

import gymnasium
import numpy as np

import depthnav.envs  # noqa: F401
from depthnav import objects
from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.trajectory import departure_angles, initial_state, integrate

EMBODIMENT = GenerateConfig()


def brute_force_labels(solids, pose, v, w):
    """(distance (A,), free (A,)) from first principles."""
    robot, traj = EMBODIMENT.robot, EMBODIMENT.trajectory
    traj = type(traj)(**{**vars(traj), "integration_dt": NavigateConfig().planner.integration_dt})
    angles = departure_angles(traj)
    state = initial_state(traj, len(angles))
    state[:, 3], state[:, 4] = v, w
    local = integrate(traj, robot, angles, state)[..., :2]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    wx, wy = pose[0] + c * local[..., 0] - s * local[..., 1], pose[1] + s * local[..., 0] + c * local[..., 1]
    reach = robot.radius + robot.safety_expansion
    hit = np.zeros(wx.shape, bool)
    for row in solids:
        assert row[objects.Z_BOTTOM] < robot.floor_tolerance and row[objects.Z_TOP] > robot.height  # in the band
        dx, dy = wx - row[objects.X], wy - row[objects.Y]
        if row[objects.KIND] == objects.CYLINDER:
            hit |= np.hypot(dx, dy) < reach + row[objects.HALF_A]
        else:  # distance to the rectangle, in its own frame
            cy, sy = math.cos(row[objects.YAW]), math.sin(row[objects.YAW])
            u, t = np.abs(cy * dx + sy * dy) - row[objects.HALF_A], np.abs(-sy * dx + cy * dy) - row[objects.HALF_B]
            hit |= np.hypot(np.maximum(u, 0), np.maximum(t, 0)) + np.minimum(np.maximum(u, t), 0) < reach
    first = np.where(hit.any(axis=1), hit.argmax(axis=1), hit.shape[1])
    last = local[np.arange(len(angles)), np.maximum(first - 1, 0)]
    distance = np.where(first > 0, np.hypot(last[:, 0], last[:, 1]), 0.0)
    return distance, distance >= EMBODIMENT.labels.collision_free_threshold


def test_the_expert_labels_are_the_world_checks_of_every_angle_at_each_state():
    env = gymnasium.make("depthnav/Forest-v0", barrels=7)
    checked = 0
    try:
        for seed in range(3):
            _, info = env.reset(seed=seed)
            done, actions = False, iter([20, 30, 25, 15, 35, 25, 25, 25])
            while not done:
                request = env.unwrapped.decision
                solids = env.unwrapped.episode_parts.world.solids
                distance, free = brute_force_labels(solids, request.pose, request.v, request.w)
                np.testing.assert_allclose(info["expert_distance"], distance, atol=1e-5)
                assert np.array_equal(info["expert_free"], free)
                assert info["expert_distance"].dtype == np.float32 and info["expert_free"].dtype == bool
                checked += 1
                _, _, terminated, truncated, info = env.step(next(actions, 25))
                done = terminated or truncated
    finally:
        env.close()
    assert checked >= 6
