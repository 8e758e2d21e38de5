"""Two environments in AsyncVectorEnv subprocesses drive exactly the episodes two environments in
this process drive on the same seeds and actions."""

import gymnasium
import numpy as np
from gymnasium.vector import AsyncVectorEnv

import depthnav.envs  # noqa: F401

ACTIONS = [25, 10, 40, 25, 20, 30]


def make():
    return gymnasium.make("depthnav/Forest-v0", barrels=7)


def test_async_vector_env_of_two_equals_two_environments_here():
    vector = AsyncVectorEnv([make, make])
    alone = [make(), make()]
    try:
        obs, info = vector.reset(seed=[5, 6])
        for i, env in enumerate(alone):
            mine, mine_info = env.reset(seed=5 + i)
            assert all(np.array_equal(obs[k][i], mine[k]) for k in mine)
            assert info["scene"][i] == mine_info["scene"]
        done = [False, False]
        for action in ACTIONS:
            obs, reward, terminated, truncated, info = vector.step(np.array([action, action]))
            for i, env in enumerate(alone):
                if done[i]:  # the vector env resets it now (next-step autoreset); so do we
                    mine, _ = env.reset()
                    done[i] = False
                    assert np.array_equal(obs["depth"][i], mine["depth"])
                    continue
                mine, r, te, tr, mine_info = env.step(action)
                assert all(np.array_equal(obs[k][i], mine[k]) for k in mine)
                assert (reward[i], terminated[i], truncated[i]) == (r, te, tr)
                assert np.array_equal(info["expert_distance"][i], mine_info["expert_distance"])
                done[i] = te or tr
    finally:
        vector.close()
        for env in alone:
            env.close()
