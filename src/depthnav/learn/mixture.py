"""Several training files as one training set, mixed by per-file weights.

``depthnav train --data A.h5 --data B.h5 --data-weights 1,0.5``. File i (n_i samples, weight
w_i >= 0) gives each epoch k_i = round(w_i n_i) samples, so its share of the epoch is
proportional to w_i n_i: floor(k_i / n_i) passes over all of its samples plus k_i mod n_i of them
drawn without replacement (another subset each epoch). The epoch's sum k_i samples are shuffled
together and cut into batches. Every draw comes from one torch.Generator seeded by the run seed
and the epoch (:func:`depthnav.rng.epoch_seed`), so a resumed run draws the same epochs. With
every weight 1 the epoch is the files' concatenation, shuffled by torch's own sampler exactly as
a one-file run always was (so one file trains exactly as before).

The network normalises by all the training files together, whatever their weights: the
per-pixel stats are the files' stored stats merged exactly (Chan's parallel update over the
valid counts, :class:`depthnav.stats.PixelStats`) and the prior is over all their samples.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from depthnav.errors import DepthnavError
from depthnav.learn.data import DatasetMeta, DepthDataset, first_epoch, noisy
from depthnav.learn.distributed import RankBatches, Ranks, share
from depthnav.noise import SensorNoise
from depthnav.stats import PixelStats

WEIGHT_MAX = 1000.0
"""The largest weight (each sample of that file about 1000 times an epoch)."""


def parse_weights(text: str | None) -> list[float] | None:
    """``--data-weights`` ("1,0.5") as floats; None when not given (every weight 1). Given but
    blank (an unset shell variable, say) is refused, not read as "every weight 1"."""
    if text is None:
        return None
    if not text.strip():
        raise DepthnavError("--data-weights is empty; give one number per --data (e.g. --data-weights 1,0.5), "
                            "or leave the option out for every weight 1")
    try:
        return [float(part) for part in text.split(",")]
    except ValueError:
        raise DepthnavError(f"--data-weights {text!r} must be comma-separated numbers, one per --data "
                            "(e.g. --data-weights 1,0.5)") from None


def check_weights(weights: list[float] | None, n_files: int) -> list[float]:
    """The weights of ``n_files`` training files (default: all 1), each in [0, WEIGHT_MAX] and
    at least one above 0, or a one-line DepthnavError."""
    if weights is None:
        return [1.0] * n_files
    if len(weights) != n_files:
        raise DepthnavError(f"--data-weights gives {len(weights)} weights for {n_files} --data files; give one "
                            "per file, in the same order")
    for w in weights:
        if not (math.isfinite(w) and 0.0 <= w <= WEIGHT_MAX):
            raise DepthnavError(f"--data-weights {w:g} must be a number in [0, {WEIGHT_MAX:g}] (a file's share "
                                "of each epoch is proportional to weight x samples)")
    if not any(w > 0 for w in weights):
        raise DepthnavError("--data-weights are all 0, so no sample would be trained on; give at least one "
                            "file a weight above 0")
    return [float(w) for w in weights]


@dataclass(frozen=True)
class Mixture:
    """How one epoch draws from the training files."""

    sizes: tuple[int, ...]
    """Samples of each file, in --data order."""
    weights: tuple[float, ...]

    @property
    def plain(self) -> bool:
        """Every weight 1: the epoch is one shuffled pass over the concatenation."""
        return all(w == 1.0 for w in self.weights)

    @property
    def counts(self) -> list[int]:
        """Samples each file gives an epoch: round(weight x samples)."""
        return [math.floor(w * n + 0.5) for n, w in zip(self.sizes, self.weights)]

    @property
    def epoch_samples(self) -> int:
        return sum(self.counts)

    def steps(self, batch_size: int, ranks: Ranks = Ranks()) -> int:
        """Optimiser steps an epoch takes (one rank: ceil(epoch_samples / batch_size))."""
        return len(RankBatches(self.epoch_samples, batch_size, 0, ranks))

    def order(self, seed: int) -> torch.Tensor:
        """One epoch's (epoch_samples,) int64 indices into the concatenation, drawn from a
        generator seeded with ``seed``: each file's passes and subset, then one shuffle."""
        generator = torch.Generator().manual_seed(seed)
        offsets = np.cumsum([0, *self.sizes])
        parts = []
        for i, (n, k) in enumerate(zip(self.sizes, self.counts)):
            passes, rest = divmod(k, n)
            parts += [torch.arange(n) + int(offsets[i])] * passes
            if rest:
                parts.append(torch.randperm(n, generator=generator)[:rest] + int(offsets[i]))
        order = torch.cat(parts)
        return order[torch.randperm(len(order), generator=generator)]


def check_epoch(mixture: Mixture) -> None:
    """Refuse weights so small that an epoch would hold no sample."""
    if mixture.epoch_samples == 0:
        raise DepthnavError(f"--data-weights {','.join(f'{w:g}' for w in mixture.weights)} give each epoch "
                            f"round(weight x samples) = 0 samples of files of {list(mixture.sizes)} samples; "
                            "raise the weights")


class MixtureBatches(Sampler[list[int]]):
    """This rank's share of each global batch of one weighted epoch: :meth:`Mixture.order` cut
    into batches of ``batch_size``, each split across torchrun ranks as
    :class:`~depthnav.learn.distributed.RankBatches` splits it (so N processes see the one-process
    batches; a last batch smaller than the world size is dropped)."""

    def __init__(self, mixture: Mixture, batch_size: int, seed: int, ranks: Ranks) -> None:
        self.mixture, self.batch_size, self.seed, self.ranks = mixture, batch_size, seed, ranks

    def __iter__(self) -> Iterator[list[int]]:
        order = self.mixture.order(self.seed).tolist()
        for start in range(0, len(order), self.batch_size):
            batch = order[start:start + self.batch_size]
            if len(batch) >= self.ranks.world:
                yield share(batch, self.ranks)

    def __len__(self) -> int:
        return self.mixture.steps(self.batch_size, self.ranks)


class MixedDataset(Dataset):
    """Several files' :class:`~depthnav.learn.data.DepthDataset` (built without noise) as one:
    sample j of file i is index offsets[i] + j. The training noise is keyed by that index (and
    the epoch), so no two samples of the mixture share their noise."""

    def __init__(self, parts: list[DepthDataset], noise: SensorNoise | None = None) -> None:
        self.parts = parts
        self.offsets = np.cumsum([0, *(len(p) for p in parts)])
        self.targets = torch.cat([p.targets for p in parts])
        self.noise = noise
        self.epoch: int | None = first_epoch(noise)
        """As :attr:`DepthDataset.epoch`: set it before each epoch's loader."""

    @property
    def in_memory(self) -> bool:
        return all(p.in_memory for p in self.parts)

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        depth, target = self.__getitems__([index])
        return depth[0], target[0]

    def __getitems__(self, indices: list[int]) -> tuple[torch.Tensor, torch.Tensor]:
        """The batch of ``indices`` into the concatenation: ((B, H, W) depth, (B, ...) targets),
        each file's images read by its own dataset, in the order asked."""
        idx = np.asarray(indices, dtype=np.int64)
        owner = np.searchsorted(self.offsets, idx, side="right") - 1
        pieces, rows = [], []
        for i, part in enumerate(self.parts):
            mine = np.flatnonzero(owner == i)
            if mine.size:
                pieces.append(part.clean((idx[mine] - self.offsets[i]).tolist())[0])
                rows.append(mine)
        stacked = torch.cat(pieces)
        images = torch.empty_like(stacked)
        images[torch.from_numpy(np.concatenate(rows))] = stacked
        return noisy(self.noise, self.epoch, images, indices), self.targets[torch.from_numpy(idx)]


def merged_stats(metas: list[DatasetMeta]) -> PixelStats:
    """The per-pixel stats of every image of ``metas`` together, merged from each file's stored
    (count, mean, std) (m2 = std^2 x count) in --data order."""
    total = PixelStats.empty(metas[0].image_size)
    for meta in metas:
        count = np.asarray(meta.count, dtype=np.int64)
        total = total.merge(PixelStats(meta.n_samples, count, np.asarray(meta.mean, np.float64),
                                       np.asarray(meta.std, np.float64) ** 2 * count))
    return total


def training_meta(metas: list[DatasetMeta]) -> DatasetMeta:
    """What the model and its prior are built from: the one file's own metadata, or for several
    the first's grid, embodiment and identity with every file's samples, merged stats and
    concatenated (N, A) distances."""
    if len(metas) == 1:
        return metas[0]
    stats = merged_stats(metas)
    return dataclasses.replace(metas[0], n_samples=sum(m.n_samples for m in metas), mean=stats.mean,
                               std=stats.std, valid_fraction=stats.valid_fraction, count=stats.count,
                               distance=np.concatenate([m.distance for m in metas]))


def file_records(metas: list[DatasetMeta], weights: list[float]) -> list[dict[str, Any]]:
    """The training files as a checkpoint records them: path, schema version, seed, split,
    samples and weight, in --data order."""
    return [{"path": str(m.path), "schema_version": m.schema_version, "seed": m.seed, "split": m.split,
             "n_samples": m.n_samples, "weight": float(w)} for m, w in zip(metas, weights)]


MIXTURE_TEXT = re.compile(r"^[0-9.eE+-]+$|,")
"""A number or a comma list (no AlexNet weights file is named so): ``train --weights`` given
mixture weights, checked as ``--data-weights``."""


def weights_options(weights: str | None, data_weights: str | None) -> tuple[str | None, str | None]:
    """(AlexNet weights, mixture weights) of train's ``--weights`` and ``--data-weights``: a
    ``--weights 1,0.5`` that names no file means mixture weights, as issue 22 wrote it."""
    if weights is not None and MIXTURE_TEXT.search(weights) and not Path(weights).exists():
        if data_weights is not None:
            raise DepthnavError("--weights (as mixture weights) and --data-weights both given; pass one of them")
        return None, weights
    return weights, data_weights
