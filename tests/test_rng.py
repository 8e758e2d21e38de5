"""The named random streams: no two share a spawn key, and experiment factors draw apart."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from depthnav import rng
from depthnav.config import CameraConfig, NavigateConfig
from depthnav.config.noise import PRESETS
from depthnav.noise import SensorNoise


def _state(seed: int, key: tuple[int, ...]) -> tuple[int, ...]:
    return tuple(np.random.SeedSequence(entropy=seed, spawn_key=key).generate_state(4))


def test_no_two_streams_hand_out_the_same_spawn_key():
    rng.check_table(rng.STREAMS)
    keys = {}
    for name, stream in rng.STREAMS.items():  # every key of small indices, drawn for real
        for indices in itertools.product(range(3), repeat=stream.arity):
            state = _state(0, rng.spawn_key(name, *indices))
            assert state not in keys, f"{name}{indices} and {keys[state]} draw the same bits"
            keys[state] = f"{name}{indices}"


def test_the_table_check_catches_a_shared_tag_and_arity():
    doubled = {**rng.STREAMS, "copy": rng.Stream(rng.STREAMS["sector/pair"].tag, 1, "pair")}
    with pytest.raises(AssertionError, match="share tag 7 and arity 1"):
        rng.check_table(doubled)


def test_a_stream_takes_exactly_its_indices():
    with pytest.raises(AssertionError, match="takes 1 indices"):
        rng.generator("sector/pair", 0, 1, 2)


def test_sensor_noise_and_sector_start_goal_draws_are_independent():
    """Image n of pair 7's episodes and pair n's start/goal once shared SeedSequence(0, (7, n))."""
    from depthnav.navigate.worlds.sector import sector_pair

    seed = NavigateConfig().seed
    pairs = {p: rng.generator("sector/pair", seed, p).random(8) for p in range(12)}
    for pair, image in itertools.product(range(12), range(12)):
        noise = rng.generator("navigate/noise", seed, 0, pair, image).random(8)
        assert not any(np.array_equal(noise, draws) for draws in pairs.values())
    # and the draws the planners see are those of the table: the pair's sectors come from its stream
    start, goal = sector_pair(9, seed, 3)
    again = rng.generator("sector/pair", seed, 3)
    assert start == int(again.integers(9))
    # the noise a navigation image gets is not its scene's or pair's draw: correlation over many keys
    a = np.array([rng.generator("navigate/noise", seed, 0, p, n).random() for p in range(30) for n in range(30)])
    b = np.array([rng.generator("sector/pair", seed, n).random() for p in range(30) for n in range(30)])
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.15


def test_training_noise_is_not_the_scene_of_its_sample():
    camera = CameraConfig()
    depth = np.full((camera.height, camera.width), 2.0, np.float32)
    augment = SensorNoise(PRESETS["kinect"], camera, "train/augment", 0)
    scene = rng.generator("scene/train", 0, 5).random(4)
    assert not np.array_equal(rng.generator("train/augment", 0, 0, 5).random(4), scene)
    assert np.array_equal(augment.image(depth, 0, 5), augment.image(depth, 0, 5), equal_nan=True)
