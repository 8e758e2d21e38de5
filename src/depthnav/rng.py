"""The named random streams: every random draw in depthnav comes from one row of :data:`STREAMS`.

A stream is a tag and an arity. Its generator for a run seed and ``arity`` indices is PCG64 over
``SeedSequence(entropy=seed, spawn_key=(tag, *indices))``. Two streams never hand out the same
spawn key, because no two rows share both tag and arity (a key of another length is another
key), which :func:`check_table` asserts and the tests check. So two experiment factors (where
the obstacles stand, what the sensor's noise does, where an episode starts) never draw the same
random bits, whatever their seeds and indices.

Tags are those of the streams' first version wherever they were already apart, so datasets,
forests, sector layouts and start/goal pairs are unchanged. Version 2 of the table
(:data:`STREAMS_VERSION`, recorded in every artifact's provenance) gave the noise streams tags of
their own: before it, training augmentation was keyed by (epoch, sample) alone, which for epoch 0
is the key of the train split's scene of that sample, and navigation noise by (scene, image),
which in a sector world is the key of another episode's start and goal. Results drawn from those
streams (``train --augment``, ``evaluate --noise``, ``navigate --sensor-noise``, ``inspect
--noise``, ``predict --noise``) differ from version 1's.

The training loader's shuffle is torch's, seeded by :func:`epoch_seed` (torch's own generator, a
space apart from numpy's).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STREAMS_VERSION = 2
"""Bumped whenever a stream's tag, arity or meaning changes (results drawn from it change). A new
stream with a key of its own (``generate/jitter``) changes no existing draw, so it bumps nothing."""


@dataclass(frozen=True)
class Stream:
    """One named stream: ``tag`` leads every spawn key, followed by ``arity`` indices."""

    tag: int
    arity: int
    indices: str
    """What the indices are, in order."""


STREAMS: dict[str, Stream] = {
    "scene/train": Stream(0, 1, "sample"),
    "scene/test": Stream(1, 1, "sample"),
    "sector/layout/sector_sparse": Stream(2, 1, "layout attempt"),
    "sector/layout/sector_dense": Stream(3, 1, "layout attempt"),
    "sector/pair": Stream(7, 1, "start/goal pair"),
    "generate/noise": Stream(7, 2, "split tag, sample"),
    "forest/sparse": Stream(0, 2, "barrel count, scene"),
    "forest/dense": Stream(1, 2, "barrel count, scene"),
    "navigate/planner": Stream(9, 2, "barrel count, scene"),
    "train/augment": Stream(11, 2, "epoch, sample"),
    "evaluate/noise": Stream(12, 1, "sample"),
    "navigate/noise": Stream(13, 3, "barrel count, scene, image"),
    "inspect/noise": Stream(14, 1, "sample"),
    "predict/noise": Stream(15, 1, "frame"),
    "generate/jitter": Stream(16, 2, "split tag, sample"),
    "generate/backdrop": Stream(17, 2, "split tag, sample"),
    "export/ood": Stream(18, 1, "sample"),
    "envs/episode": Stream(19, 1, "reset seed"),
}
"""Every stream: name -> (tag, arity). Entropy is the run's seed (``sector/layout/*``: the
layout's ``sector.world_seed``; ``evaluate/noise`` and ``predict/noise``: ``--noise-seed``).
``envs/episode`` draws which world episode a Gymnasium environment's ``reset(seed=S)`` and the
resets after it drive (:mod:`depthnav.envs.episodes`), keyed by S."""


def check_table(table: dict[str, Stream]) -> None:
    """Raise AssertionError when two streams of ``table`` could hand out the same spawn key."""
    seen: dict[tuple[int, int], str] = {}
    for name, stream in table.items():
        key = (stream.tag, stream.arity)
        assert key not in seen, f"streams {seen[key]!r} and {name!r} share tag {stream.tag} and arity {stream.arity}"
        seen[key] = name


def spawn_key(name: str, *indices: int) -> tuple[int, ...]:
    """The spawn key of stream ``name`` at ``indices`` (their count must be the stream's arity)."""
    stream = STREAMS[name]
    assert len(indices) == stream.arity, f"stream {name!r} takes {stream.arity} indices, got {indices}"
    return (stream.tag, *(int(i) for i in indices))


def generator(name: str, seed: int, *indices: int) -> np.random.Generator:
    """The generator of stream ``name`` for run seed ``seed`` (a non-negative int) at ``indices``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(entropy=seed,
                                                                      spawn_key=spawn_key(name, *indices))))


def integer_seed(name: str, seed: int, *indices: int) -> int:
    """A 32-bit seed drawn from stream ``name`` (for code that takes an integer seed)."""
    return int(np.random.SeedSequence(entropy=seed, spawn_key=spawn_key(name, *indices)).generate_state(1)[0])


def epoch_seed(seed: int, epoch: int) -> int:
    """The torch seed of training epoch ``epoch``'s shuffle (and of its torchrun batch split)."""
    return seed * 1_000_003 + epoch


check_table(STREAMS)
