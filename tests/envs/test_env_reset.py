"""Seeded resets: the same seed gives the same world and the same first observation, the resets
after it the same sequence; an episode named in options is navigate's episode."""

import gymnasium
import numpy as np

import depthnav.envs  # noqa: F401
from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.navigate.specs import EpisodeSpec, spec_world
from depthnav.navigate.runner import EpisodeRunner


def _first(env, **reset):
    obs, info = env.reset(**reset)
    return obs, info, env.unwrapped.episode_parts.world.solids.copy()


def _same(a, b) -> bool:
    return all(np.array_equal(a[0][k], b[0][k]) for k in a[0]) and np.array_equal(a[2], b[2]) \
        and (a[1]["barrels"], a[1]["scene"]) == (b[1]["barrels"], b[1]["scene"])


def test_a_seed_gives_the_same_world_and_first_observation_in_two_environments():
    one, two = gymnasium.make("depthnav/Forest-v0"), gymnasium.make("depthnav/Forest-v0")
    try:
        first = _first(one, seed=11)
        assert _same(first, _first(two, seed=11))
        assert _same(_first(one), _first(two))  # the next draw of the same stream
        assert not _same(first, _first(one, seed=12))
        assert _same(first, _first(one, seed=11))
        assert first[1]["barrels"] in (3, 5, 7)
    finally:
        one.close()
        two.close()


def test_an_episode_named_in_options_is_navigates(tmp_path):
    env = gymnasium.make("depthnav/Forest-v0", overrides=["seed=3"])
    try:
        obs, info = env.reset(options={"barrels": 7, "scene": 4})
        world = env.unwrapped.episode_parts.world
        nav = NavigateConfig(seed=3)
        expected = spec_world(nav, GenerateConfig(), EpisodeSpec(0, "exhaustive", "perception", "sparse", 7, 4, 5))
        assert np.array_equal(world.solids, expected.solids)
        assert (info["barrels"], info["scene"], info["outcome"], info["time"]) == (7, 4, None, 0.0)
        # the first image is the one navigate's first replanning renders, NaN for no return
        renderer = EpisodeRunner(nav, GenerateConfig(), {}).renderers.renderer(expected)
        image = renderer.render(None, expected.start)
        assert np.array_equal(np.where(np.isinf(obs["depth"]), np.nan, obs["depth"]), image, equal_nan=True)
        np.testing.assert_allclose(obs["goal"], [8.0, 0.0])
        assert np.array_equal(obs["velocity"], [0.0, 0.0])
    finally:
        env.close()


def test_sector_and_file_worlds_reset_to_their_episodes():
    sector = gymnasium.make("depthnav/SectorSparse-v0")
    indoor = gymnasium.make("depthnav/World-v0", world="configs/worlds/indoor.yaml")
    try:
        _, info = sector.reset(seed=0)
        assert info["barrels"] == 0 and info["scene"] >= 0
        obs, info = indoor.reset(options={"scene": 21})
        assert info["scene"] == 21 and np.abs(obs["goal"]).max() <= indoor.unwrapped.settings.extent
        assert obs in indoor.observation_space
    finally:
        sector.close()
        indoor.close()
