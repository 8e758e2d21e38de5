"""Assembly of a generated dataset: finished blocks written into ``OUT.partial/assembled.h5`` in
block order as they become available (or into shard files and a file of virtual datasets over
them), statistics merged in that order, the file moved to ``OUT`` only when complete."""

from __future__ import annotations

import dataclasses
import os
import shutil
import time
from pathlib import Path
from typing import Iterable

import numpy as np

from depthnav.config import GenerateConfig, to_dict
from depthnav.config.noise import resolve_noise
from depthnav.dataset import DatasetWriter, write_virtual
from depthnav.generate.partial import PartialRun
from depthnav.provenance import provenance
from depthnav.stats import PixelStats
from depthnav.trajectory import departure_angles, pose_times


def n_blocks(cfg: GenerateConfig) -> int:
    """Blocks of ``block_size`` samples (the last may be short)."""
    return -(-cfg.samples // cfg.block_size)


def noise_provenance(cfg: GenerateConfig) -> dict[str, object]:
    """The noise a file's images carry, for its provenance: nothing for clean files."""
    if cfg.noise == "none":
        return {}
    return {"noise": {"setting": cfg.noise, "parameters": to_dict(resolve_noise(cfg.noise, "noise"))}}


class Assembler:
    """Writes finished blocks into ``OUT.partial/assembled.h5`` in block order as they become
    available, merging their statistics in that order, and moves the file to ``out`` at the end.

    The part files stay the source of truth: a resumed run assembles again from scratch.
    """

    def __init__(self, cfg: GenerateConfig, partial: PartialRun, poses: np.ndarray, shards: Path | None = None,
                 shard_size: int = 0) -> None:
        """Args:
            poses: (n_angles, n_poses, 3) the trajectory family the labels were computed on.
            shards: with ``shard_size``, the shard directory's final name (``OUT.shards``): the
                samples go to shard files of ``shard_size`` samples there, and the file at
                ``out`` holds virtual datasets over them.
        """
        self.cfg, self.partial = cfg, partial
        self.tmp = partial.root / "assembled.h5"
        self.provenance = provenance(seed=cfg.seed, split=cfg.split, **noise_provenance(cfg))
        self.family = (departure_angles(cfg.trajectory), poses, pose_times(cfg.trajectory))
        self.shard_size, self.shards = shard_size, shards
        self.shard, self.shard_stats = -1, PixelStats.empty((cfg.camera.height, cfg.camera.width))
        self.writer: DatasetWriter | None = None
        if shard_size:
            shutil.rmtree(partial.root / shards.name, ignore_errors=True)  # assembled again from the parts
            (partial.root / shards.name).mkdir()
        else:
            self.writer = DatasetWriter(self.tmp, cfg, cfg.scene.n_cans, *self.family, self.provenance)
        self.stats = PixelStats.empty((cfg.camera.height, cfg.camera.width))
        self.available: set[int] = set()
        self.next_block = 0
        self.seconds = 0.0
        self.closed = False

    def ready(self, blocks: Iterable[int]) -> None:
        """Note finished blocks and write every block that is now next in order."""
        t0 = time.perf_counter()
        self.available.update(blocks)
        while self.next_block in self.available:
            self._write(self.next_block)
            self.available.discard(self.next_block)
            self.next_block += 1
        self.seconds += time.perf_counter() - t0

    def _write(self, block: int) -> None:
        part = self.partial.read_block(block)
        offsets, data = part["depth_offsets"], part["depth_chunks"]
        chunks = [data[offsets[i]:offsets[i + 1]].tobytes() for i in range(len(offsets) - 1)]
        start = block * self.cfg.block_size
        block_stats = PixelStats(int(part["stats_n_images"]), part["stats_count"], part["stats_mean"],
                                 part["stats_m2"])
        if self.shard_size:
            self._open_shard(start // self.shard_size)
            start -= self.shard * self.shard_size
            self.shard_stats = self.shard_stats.merge(block_stats)
        assert self.writer is not None
        self.writer.write_block(start, chunks, part)
        self.stats = self.stats.merge(block_stats)

    def _open_shard(self, shard: int) -> None:
        """Finish the open shard file and start shard ``shard`` (consecutive samples)."""
        if shard == self.shard:
            return
        self._finish_shard()
        cfg, size = self.cfg, self.shard_size
        first = shard * size
        part_cfg = dataclasses.replace(cfg, samples=min(size, cfg.samples - first))
        path = self.partial.root / self.shards.name / f"shard-{shard:05d}.h5"
        self.writer = DatasetWriter(path, part_cfg, cfg.scene.n_cans, *self.family,
                                    {**self.provenance, "shard": shard, "first_sample": first})
        self.writer.file.attrs["shard_first_sample"] = first
        self.shard, self.shard_stats = shard, PixelStats.empty((cfg.camera.height, cfg.camera.width))

    def _finish_shard(self) -> None:
        if self.writer is not None and self.shard >= 0:
            self.writer.finish(self.shard_stats)
            self.writer = None

    def finish(self, out: Path) -> None:
        """Store the statistics, close the file and move it to ``out``; drop the partial run."""
        assert self.next_block == n_blocks(self.cfg), "every block must be written first"
        t0 = time.perf_counter()
        if self.shard_size:
            self._finish_shard()
            self.closed = True
            names = sorted(p.name for p in (self.partial.root / self.shards.name).iterdir())
            write_virtual(self.tmp, self.cfg, [Path(self.shards.name) / n for n in names], self.stats,
                          {**self.provenance, "shard_size": self.shard_size})
            if self.shards.exists():
                shutil.rmtree(self.shards)  # the replaced run's shards (--overwrite)
            os.replace(self.partial.root / self.shards.name, self.shards)
        else:
            assert self.writer is not None
            self.writer.finish(self.stats)
            self.closed = True
            if self.shards is not None and self.shards.exists():
                shutil.rmtree(self.shards)  # a sharded run this one replaces
        os.replace(self.tmp, out)
        self.partial.remove()
        self.seconds += time.perf_counter() - t0

    def close(self) -> None:
        """Close an unfinished file (after a failure: its own error must not hide the first)."""
        if not self.closed:
            self.closed = True
            try:
                if self.writer is not None:
                    self.writer.close()
            except OSError:
                pass
