"""Shard files of a sharded dataset: their layout and names, the writer of one shard, the dask
task that writes a shard from its block parts, and the summaries the client merges.

A sharded dataset ``OUT`` is a small file of HDF5 virtual datasets over ``OUT.shards/``, whose
shard ``k`` holds samples ``k * shard_size`` onwards. Shards are named
``shard-KKKKK-TOKEN.h5``, TOKEN a digest of the run's manifest and the shard size, so files of
equal name hold equal arrays: a run that replaces a dataset (``--overwrite``) moves its shards in
beside the old ones, swaps ``OUT`` and only then deletes the old shards, and a reader opening
``OUT`` at any moment finds the shards it names. Unfinished shards live in
``OUT.partial/OUT.shards/`` until the run's end.

On dask each shard is a task of its own, run by whichever worker is free once the shard's blocks
are done: it writes the shard file from the block parts, stores a summary of the shard's
statistics (the nodes of :class:`~depthnav.generate.stats_tree.StatsTree` its blocks make, a few
(H, W) arrays) and returns that summary, so the client merges statistics without reading an image.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import h5py
import numpy as np
import yaml

from depthnav.config import GenerateConfig, from_dict
from depthnav.dataset import DatasetWriter
from depthnav.errors import DepthnavError
from depthnav.generate.partial import PartialRun
from depthnav.generate.stats_tree import Node, StatsTree
from depthnav.stats import PixelStats

DASK_SHARD_BLOCKS = 128
"""Blocks per shard of a dask run without --shard-size (6,400 samples at the default block
size): a power of two, so each shard's statistics are one node of the merge tree."""


def shard_dir(out: Path) -> Path:
    """Where the shard files of the sharded dataset ``out`` live: ``OUT.shards`` beside it."""
    return out.with_name(out.stem + ".shards")


@dataclass(frozen=True)
class ShardLayout:
    """Which samples and blocks each shard holds, and the shard files' names."""

    samples: int
    block_size: int
    shard_size: int
    """Samples per shard (a multiple of block_size; the last shard may be short)."""
    directory: str
    """The shard directory's name, ``OUT.shards``."""
    token: str
    """8 hex digits of the run's manifest hash and shard_size."""

    @classmethod
    def of(cls, cfg: GenerateConfig, out: Path, shard_size: int, identity: np.ndarray) -> "ShardLayout":
        """The layout of run ``identity`` (:attr:`PartialRun.identity`) writing ``out``."""
        token = hashlib.sha256(identity.tobytes() + str(shard_size).encode()).hexdigest()[:8]
        return cls(cfg.samples, cfg.block_size, shard_size, shard_dir(out).name, token)

    @property
    def n_shards(self) -> int:
        return -(-self.samples // self.shard_size)

    @property
    def n_blocks(self) -> int:
        return -(-self.samples // self.block_size)

    def shard_of(self, block: int) -> int:
        return block * self.block_size // self.shard_size

    def blocks(self, shard: int) -> range:
        per = self.shard_size // self.block_size
        return range(shard * per, min((shard + 1) * per, self.n_blocks))

    def first(self, shard: int) -> int:
        """The dataset index of the shard's sample 0."""
        return shard * self.shard_size

    def count(self, shard: int) -> int:
        return min(self.shard_size, self.samples - self.first(shard))

    def relative(self, shard: int) -> Path:
        """The shard file relative to the directory of ``OUT``: ``OUT.shards/shard-KKKKK-TOKEN.h5``."""
        return Path(self.directory) / f"shard-{shard:05d}-{self.token}.h5"


def block_stats(part: dict[str, np.ndarray]) -> PixelStats:
    """The statistics a block part carries."""
    return PixelStats(int(part["stats_n_images"]), part["stats_count"], part["stats_mean"], part["stats_m2"])


def block_chunks(part: dict[str, np.ndarray]) -> list[bytes]:
    """A block part's depth images, each encoded as the file stores its chunk."""
    offsets, data = part["depth_offsets"], part["depth_chunks"]
    return [data[offsets[i]:offsets[i + 1]].tobytes() for i in range(len(offsets) - 1)]


class ShardWriter:
    """Writes shard ``shard`` into ``root / layout.relative(shard)`` (under a temporary name until
    :meth:`finish`): feed it the shard's blocks in order."""

    def __init__(self, root: Path, cfg: GenerateConfig, layout: ShardLayout, shard: int,
                 family: tuple[np.ndarray, np.ndarray, np.ndarray], provenance: dict[str, Any]) -> None:
        """Args:
            family: (angles (A,) rad, poses (A, P, 3) m and rad, times (P,) s) of the labels.
            provenance: the run's; the shard's index, its first sample and the host and PID of
                the process writing it are added.
        """
        self.layout, self.shard = layout, shard
        self.path = root / layout.relative(shard)
        self.tmp = self.path.with_name(f"{self.path.name}.{os.getpid()}.tmp")
        self.path.parent.mkdir(exist_ok=True)
        first = layout.first(shard)
        part_cfg = dataclasses.replace(cfg, samples=layout.count(shard))
        self.writer = DatasetWriter(self.tmp, part_cfg, cfg.scene.n_cans, *family,
                                    {**provenance, "shard": shard, "first_sample": first,
                                     "written_by": f"{socket.gethostname()}:{os.getpid()}"})
        self.writer.file.attrs["shard_first_sample"] = first
        self.own = StatsTree(len(layout.blocks(shard)))
        self.nodes = StatsTree(layout.n_blocks)

    def add(self, block: int, part: dict[str, np.ndarray]) -> None:
        """Write block ``block`` (a part as :meth:`PartialRun.read_block` returns it)."""
        blocks = self.layout.blocks(self.shard)
        assert block in blocks, (block, self.shard)
        self.writer.write_block(block * self.layout.block_size - self.layout.first(self.shard), block_chunks(part), part)
        stats = block_stats(part)
        self.own.add(0, block - blocks.start, stats)
        self.nodes.add(0, block, stats)

    def finish(self) -> list[Node]:
        """Store the shard's own statistics, put the file in place; its nodes of the dataset's
        merge tree."""
        self.writer.finish(self.own.root())
        os.replace(self.tmp, self.path)
        return self.nodes.summary()

    def close(self) -> None:
        """Close and drop an unfinished shard (after a failure)."""
        try:
            self.writer.close()
        except (OSError, ValueError):
            pass
        self.tmp.unlink(missing_ok=True)


def pack_nodes(nodes: list[Node]) -> dict[str, np.ndarray]:
    """Tree nodes as arrays: level, index, n_images (k,); count, mean, m2 (k, H, W)."""
    return {"level": np.array([n[0] for n in nodes], np.int64), "index": np.array([n[1] for n in nodes], np.int64),
            "n_images": np.array([n[2].n_images for n in nodes], np.int64),
            "count": np.stack([n[2].count for n in nodes]), "mean": np.stack([n[2].mean for n in nodes]),
            "m2": np.stack([n[2].m2 for n in nodes])}


def unpack_nodes(arrays: dict[str, np.ndarray]) -> list[Node]:
    return [(int(arrays["level"][i]), int(arrays["index"][i]),
             PixelStats(int(arrays["n_images"][i]), arrays["count"][i], arrays["mean"][i], arrays["m2"][i]))
            for i in range(len(arrays["level"]))]


def finished_shard(partial: PartialRun, layout: ShardLayout, shard: int, live: Path) -> list[Node] | None:
    """The statistics nodes of shard ``shard`` if this run already wrote it (its summary is in
    ``partial`` and its file complete, in the partial run or already moved to ``live``)."""
    summary = partial.read_summary(shard)
    if summary is None:
        return None
    for root in (partial.root, live.parent):
        path = root / layout.relative(shard)
        try:
            with h5py.File(path, "r") as f:
                if f.attrs.get("complete", False):
                    return unpack_nodes(summary)
        except OSError:
            continue
    return None


class ShardsLeft:
    """The shards a dask run has still to write, each with its blocks not in ``done`` (on disk),
    found as the cluster takes them, so a run of millions of blocks starts at once. A shard
    this run wrote already (in the partial run or moved to ``live``) goes to ``ready`` as it
    is met; ``reused(blocks)`` is told the blocks that are not generated again."""

    def __init__(self, partial: PartialRun, layout: ShardLayout, live: Path, done: set[int],
                 ready: Callable[[int, list[Node]], None], reused: Callable[[range | list[int]], object]) -> None:
        self.partial, self.layout, self.live, self.done = partial, layout, live, done
        self.ready, self.on_reuse = ready, reused
        self.reused = 0
        """Blocks met so far that are not generated again (in a written shard or on disk)."""

    def __iter__(self) -> Iterator[tuple[int, list[int]]]:
        for shard in range(self.layout.n_shards):
            blocks = self.layout.blocks(shard)
            nodes = finished_shard(self.partial, self.layout, shard, self.live)
            kept = blocks if nodes is not None else [b for b in blocks if b in self.done]
            self.reused += len(kept)
            self.on_reuse(kept)
            if nodes is not None:
                self.ready(shard, nodes)
                continue
            yield shard, [b for b in blocks if b not in self.done]


class ShardWorker:
    """A dask worker's shard writer: item (shard, results of its block tasks) -> (shard, nodes)."""

    def __init__(self, cfg: GenerateConfig, partial: PartialRun, layout: ShardLayout,
                 family: tuple[np.ndarray, np.ndarray, np.ndarray], provenance: dict[str, Any], live: Path) -> None:
        self.cfg, self.partial, self.layout = cfg, partial, layout
        self.family, self.provenance, self.live = family, provenance, live

    def __call__(self, item: tuple[int, list[Any]]) -> tuple[int, list[Node], float]:
        """(shard, its statistics nodes, seconds spent) for item (shard, its blocks' results)."""
        started = time.perf_counter()
        shard = item[0]
        done = finished_shard(self.partial, self.layout, shard, self.live)  # a task run again
        if done is not None:
            return shard, done, time.perf_counter() - started
        host = socket.gethostname()
        try:
            parts = [(b, self.partial.read_block(b)) for b in self.layout.blocks(shard)]
        except OSError as exc:
            raise DepthnavError(f"dask worker on {host} cannot read the block parts in {self.partial.root} "
                                f"({exc.strerror or exc}); --out must be on storage every worker and the client "
                                "share") from None
        writer = None
        try:
            writer = ShardWriter(self.partial.root, self.cfg, self.layout, shard, self.family, self.provenance)
            for block, part in parts:
                writer.add(block, part)
            nodes = writer.finish()
            self.partial.write_summary(shard, pack_nodes(nodes))
        except OSError as exc:
            if writer is not None:
                writer.close()
            raise DepthnavError(f"dask worker on {host} cannot write shard {shard} under {self.partial.root} "
                                f"({getattr(exc, 'strerror', None) or exc}); --out must be on storage every "
                                "worker and the client share, with room to spare") from None
        self.partial.remove_blocks(self.layout.blocks(shard))  # the shard holds them now
        return shard, nodes, time.perf_counter() - started


def shard_worker(config_yaml: str, root: str, layout: ShardLayout, family: tuple[np.ndarray, np.ndarray, np.ndarray],
                 provenance: dict[str, Any], live: str) -> ShardWorker:
    """The task factory of the dask shard tasks (built once per worker thread)."""
    cfg = from_dict(GenerateConfig, yaml.safe_load(config_yaml))
    return ShardWorker(cfg, PartialRun(Path(root)), layout, family, provenance, Path(live))


def publish_shards(partial: PartialRun, layout: ShardLayout, live: Path) -> None:
    """Move the run's finished shards from the partial run into ``live`` (``OUT.shards``), beside
    any old ones: a whole-directory rename when there is no ``live`` yet."""
    work = partial.root / layout.directory
    if not live.exists() and work.is_dir():
        os.replace(work, live)
        return
    live.mkdir(exist_ok=True)
    for shard in range(layout.n_shards):
        name = layout.relative(shard).name
        if (work / name).is_file():
            os.replace(work / name, live / name)
    shutil.rmtree(work, ignore_errors=True)


def prune_shards(live: Path, keep: list[Path]) -> None:
    """Delete every file in ``live`` that ``keep`` (the new dataset's shards) does not name."""
    names = {p.name for p in keep}
    for path in live.iterdir():
        if path.name not in names:
            shutil.rmtree(path) if path.is_dir() else path.unlink()
