"""Both checkers pass on both action spaces (Gymnasium's check_env, with its seeded-determinism
checks, and Stable-Baselines3's), and the NaN encoding fails Gymnasium's for the reason documented."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import depthnav.envs  # noqa: F401  registers the ids


@pytest.mark.parametrize("action", ["angle", "velocity"])
def test_both_checkers_pass(action):
    env = gymnasium.make("depthnav/Forest-v0", action=action, barrels=5)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # their advice (infinite bounds, a 2-D image, a [-1, 1] box)
            gymnasium_check_env(env.unwrapped)
            sb3_check_env(env.unwrapped)
    finally:
        env.close()


def test_nan_depth_is_the_renderers_image_and_fails_only_gymnasiums_determinism_check():
    plain = gymnasium.make("depthnav/Forest-v0", barrels=5)
    nan = gymnasium.make("depthnav/Forest-v0", barrels=5, no_return="nan")
    try:
        a, _ = plain.reset(seed=4)
        b, _ = nan.reset(seed=4)
        assert np.isnan(b["depth"]).any()
        assert np.array_equal(np.where(np.isinf(a["depth"]), np.nan, a["depth"]), b["depth"], equal_nan=True)
        assert b in nan.observation_space  # NaN pixels are members of the NaN space
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sb3_check_env(nan.unwrapped)
            with pytest.raises(AssertionError, match="non-deterministic"):  # NaN != NaN in np.allclose
                gymnasium_check_env(nan.unwrapped)
    finally:
        plain.close()
        nan.close()
