"""One block of a dataset's samples, whatever makes their scenes (:func:`make_block`: the start-pose
generator of :mod:`.stage` and the from-run generator of :mod:`.on_policy` alike), and the part
arrays it becomes (:func:`block_arrays`)."""

from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np

from depthnav import rng as streams
from depthnav.collision import PerceptionChecker
from depthnav.dataset import CHECKERS, deflate_chunk, label_key
from depthnav.labels import label_from_collisions
from depthnav.stats import PixelStats

STAGES = ("scene", "render", "perception_check", "world_check", "labels", "noise", "encode", "stats")
"""The per-sample stages each block's clocks time, in order (``stats`` once a block)."""


SceneOf = Callable[[int], tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]]
"""Sample index -> (scene to render and check, trajectories (A, P, 3), stored per-sample arrays)."""


def make_block(maker: Any, block: int, keys: list[str], scene_of: SceneOf,
               perception_of: Callable[[np.ndarray], PerceptionChecker]) -> dict[str, np.ndarray]:
    """One block of samples, whatever makes their scenes: for each index, its scene and
    trajectories (``scene_of``), the image (``maker.renderer``), PiPS (``perception_of`` those
    trajectories) and world labels (``maker.world``), the stored arrays, the noisy copy
    (``maker.noise``) and its encoding, each stage timed into ``maker.timings``."""
    cfg, t = maker.cfg, maker.timings
    images, chunks = [], []
    columns: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    for index in range(block * cfg.block_size, min((block + 1) * cfg.block_size, cfg.samples)):
        t0 = time.perf_counter()
        scene, poses, stored = scene_of(index)
        t1 = time.perf_counter()
        depth = maker.renderer.render(scene)
        t2 = time.perf_counter()
        collides = {"perception": perception_of(poses).check(depth, first_only=True)}
        t3 = time.perf_counter()
        collides["world"] = maker.world.check(poses, scene)
        t4 = time.perf_counter()
        for checker in CHECKERS:
            for name, value in vars(label_from_collisions(collides[checker], poses)).items():
                columns[label_key(checker, name)].append(value)
        for key, value in stored.items():
            columns[key].append(value)
        t5 = time.perf_counter()
        if maker.noise is not None:  # stored noisy; the labels above came from the clean image
            depth = maker.noise.image(depth, streams.STREAMS[f"scene/{cfg.split}"].tag, index)
        t6 = time.perf_counter()
        chunks.append(deflate_chunk(depth, cfg.compression_level))
        images.append(depth)
        t7 = time.perf_counter()
        for stage, dt in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t7 - t6)):
            t[stage] += dt
    return block_arrays(images, chunks, columns, t)


def block_arrays(images: list[np.ndarray], chunks: list[bytes], columns: dict[str, list[np.ndarray]],
                 timings: dict[str, float]) -> dict[str, np.ndarray]:
    """A block's part arrays: the per-sample ``columns`` stacked, the encoded depth ``chunks``
    and the statistics of the stored ``images`` (their time added to ``timings['stats']``)."""
    t0 = time.perf_counter()
    stats = PixelStats.of(np.stack(images))
    timings["stats"] += time.perf_counter() - t0
    out = {k: np.stack(v) for k, v in columns.items()}
    out["depth_chunks"] = np.frombuffer(b"".join(chunks), dtype=np.uint8)
    out["depth_offsets"] = np.cumsum([0] + [len(c) for c in chunks]).astype(np.int64)
    out["stats_count"], out["stats_mean"], out["stats_m2"] = stats.count, stats.mean, stats.m2
    out["stats_n_images"] = np.array(stats.n_images)
    return out
