"""Assembly of a generated dataset, one of two ways, both moving the result to ``OUT`` only when
complete and both merging the block statistics in the order of
:class:`~depthnav.generate.stats_tree.StatsTree` (so the same arrays and statistics come out of
either):

- :class:`Assembler` (the process pool and the in-process engine): this process writes the
  finished blocks into ``OUT.partial/assembled.h5``, or into shard files and a file of virtual
  datasets over them, in block order as they become available;
- :class:`VirtualAssembler` (dask): the workers write the shard files
  (:class:`~depthnav.generate.shards.ShardWorker`); this process merges their statistics
  summaries and writes only the file of virtual datasets.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from depthnav.config import GenerateConfig, to_dict
from depthnav.config.noise import resolve_noise
from depthnav.dataset import DatasetWriter, FromRunFile, write_virtual
from depthnav.generate.partial import PartialRun
from depthnav.generate.shards import (Node, ShardLayout, ShardWriter, block_chunks, block_stats, prune_shards,
                                      publish_shards, shard_dir)
from depthnav.generate.stats_tree import StatsTree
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


def run_provenance(cfg: GenerateConfig) -> dict[str, Any]:
    """The provenance a run's file (and each of its shards) carries."""
    return provenance(seed=cfg.seed, split=cfg.split, **noise_provenance(cfg))


def trajectory_family(cfg: GenerateConfig, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(angles (A,) rad, poses (A, P, 3), times (P,) s) as every file of the run stores them."""
    return departure_angles(cfg.trajectory), poses, pose_times(cfg.trajectory)


def finish_sharded(partial: PartialRun, cfg: GenerateConfig, layout: ShardLayout, out: Path, stats: PixelStats,
                   run_provenance: dict[str, Any]) -> None:
    """Write the file of virtual datasets over the run's finished shards, move the shards beside
    any old ones in ``OUT.shards``, swap the file in at ``out``, then delete the old shards."""
    tmp, live = partial.root / "assembled.h5", shard_dir(out)
    shards = [layout.relative(k) for k in range(layout.n_shards)]
    first = next(p for p in (partial.root / shards[0], out.parent / shards[0]) if p.is_file())
    write_virtual(tmp, cfg, shards, stats, {**run_provenance, "shard_size": layout.shard_size},
                  counts=[layout.count(k) for k in range(layout.n_shards)], template=first)
    publish_shards(partial, layout, live)
    os.replace(tmp, out)  # the commit: a reader sees the old file and its shards, or the new ones
    prune_shards(live, shards)


class Assembler:
    """Writes finished blocks into ``OUT.partial/assembled.h5`` (or, with a shard layout, into
    shard files in ``OUT.partial/OUT.shards/``) in block order as they become available, merging
    their statistics, and moves the result to ``out`` at the end.

    The part files stay the source of truth: a resumed run assembles again from scratch.
    """

    def __init__(self, cfg: GenerateConfig, partial: PartialRun, poses: np.ndarray, out: Path,
                 layout: ShardLayout | None = None, from_run: FromRunFile | None = None) -> None:
        """Args:
            poses: (n_angles, n_poses, 3) the trajectory family the labels were computed on (of
                a from-run file: the family at rest it stores).
            layout: the shards to write, for a sharded dataset at ``out``.
            from_run: write a from-run file (one file, no shards).
        """
        assert layout is None or from_run is None, "a from-run file is not sharded"
        self.cfg, self.partial, self.out, self.layout = cfg, partial, out, layout
        self.tmp = partial.root / "assembled.h5"
        self.provenance = run_provenance(cfg)
        self.family = trajectory_family(cfg, poses)
        self.writer: DatasetWriter | None = None
        self.shard: ShardWriter | None = None
        if layout is not None:
            shutil.rmtree(partial.root / layout.directory, ignore_errors=True)  # assembled again from the parts
            (partial.root / layout.directory).mkdir()
        else:
            self.writer = DatasetWriter(self.tmp, cfg, cfg.scene.n_cans, *self.family, self.provenance, from_run)
        self.tree = StatsTree(n_blocks(cfg))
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
        self.tree.add(0, block, block_stats(part))
        if self.layout is None:
            assert self.writer is not None
            self.writer.write_block(block * self.cfg.block_size, block_chunks(part), part)
            return
        shard = self.layout.shard_of(block)
        if self.shard is None or self.shard.shard != shard:
            if self.shard is not None:
                self.shard.finish()
            self.shard = ShardWriter(self.partial.root, self.cfg, self.layout, shard, self.family, self.provenance)
        self.shard.add(block, part)

    def finish(self) -> None:
        """Store the statistics, close the file and move it to ``out``; drop the partial run."""
        assert self.next_block == n_blocks(self.cfg), "every block must be written first"
        t0 = time.perf_counter()
        self.closed = True
        if self.layout is not None:
            assert self.shard is not None
            self.shard.finish()
            finish_sharded(self.partial, self.cfg, self.layout, self.out, self.tree.root(), self.provenance)
        else:
            assert self.writer is not None
            self.writer.finish(self.tree.root())
            os.replace(self.tmp, self.out)
            if shard_dir(self.out).exists():
                shutil.rmtree(shard_dir(self.out))  # the shards of a sharded dataset this file replaced
        self.partial.remove()
        self.seconds += time.perf_counter() - t0

    def close(self) -> None:
        """Close an unfinished file (after a failure: its own error must not hide the first)."""
        if not self.closed:
            self.closed = True
            try:
                if self.writer is not None:
                    self.writer.close()
                if self.shard is not None:
                    self.shard.close()
            except OSError:
                pass


class VirtualAssembler:
    """The client's part of a dask run: merges the shards' statistics nodes as the shard tasks
    finish, then writes the file of virtual datasets over the shards and moves it to ``out``."""

    def __init__(self, cfg: GenerateConfig, partial: PartialRun, out: Path, layout: ShardLayout) -> None:
        self.cfg, self.partial, self.out, self.layout = cfg, partial, out, layout
        self.provenance = run_provenance(cfg)
        self.tree = StatsTree(layout.n_blocks)
        self.shards: set[int] = set()
        self.seconds = 0.0

    def ready(self, shard: int, nodes: list[Node]) -> None:
        """Note shard ``shard`` written, with its statistics nodes."""
        t0 = time.perf_counter()
        assert shard not in self.shards, f"shard {shard} reported twice"
        self.tree.add_all(nodes)
        self.shards.add(shard)
        self.seconds += time.perf_counter() - t0

    def finish(self) -> None:
        """Write the file of virtual datasets, swap it in at ``out``; drop the partial run."""
        assert len(self.shards) == self.layout.n_shards, "every shard must be written first"
        t0 = time.perf_counter()
        finish_sharded(self.partial, self.cfg, self.layout, self.out, self.tree.root(), self.provenance)
        self.partial.remove()
        self.seconds += time.perf_counter() - t0
