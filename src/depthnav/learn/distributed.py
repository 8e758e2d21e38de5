"""Training on several processes with torchrun: DistributedDataParallel, gloo on the CPU and
NCCL on CUDA.

`torchrun --nproc-per-node N --no-python depthnav train ...` sets RANK, WORLD_SIZE and LOCAL_RANK;
:func:`start` joins the process group. Every rank draws the same shuffle as a one-process run
(torch's randperm with the epoch's generator) and takes its share of each global batch of
``batch_size`` samples, so N processes see exactly the batches one process sees, split N ways;
each rank's loss is weighted by its share, so the averaged gradient is the one-process batch's.
Rank 0 alone validates, writes checkpoints and TensorBoard, and prints. On the CPU BatchNorm
statistics stay per rank (PyTorch's SyncBatchNorm needs CUDA; on CUDA it is used).
"""

from __future__ import annotations

import datetime
import os
from dataclasses import dataclass
from typing import Iterator

import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import DataLoader, Sampler

from depthnav.errors import DepthnavError


@dataclass(frozen=True)
class Ranks:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        """The rank that validates, writes and prints."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world > 1


def launched() -> Ranks:
    """The ranks torchrun gave this process (one rank when not launched by torchrun)."""
    try:
        return Ranks(int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1)),
                     int(os.environ.get("LOCAL_RANK", 0)))
    except ValueError:
        raise DepthnavError("RANK, WORLD_SIZE and LOCAL_RANK must be integers (set by torchrun)") from None


def start(ranks: Ranks, device: torch.device) -> None:
    """Join the process group (gloo, or NCCL for CUDA), once; nothing for one rank."""
    if not ranks.distributed or dist.is_initialized():
        return
    if device.type == "cuda":
        torch.cuda.set_device(ranks.local_rank)
    try:
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo",
                                timeout=datetime.timedelta(minutes=30))
    except (RuntimeError, ValueError) as exc:
        raise DepthnavError(f"rank {ranks.rank} could not join the other {ranks.world - 1} training processes "
                            f"({str(exc).splitlines()[0][:100]}); start them all with torchrun") from None


def stop() -> None:
    if dist.is_initialized():
        dist.destroy_process_group()


def wrap(model: nn.Module, ranks: Ranks, device: torch.device) -> nn.Module:
    """``model`` in DistributedDataParallel (SyncBatchNorm on CUDA); ``model`` for one rank."""
    if not ranks.distributed:
        return model
    if device.type == "cuda":
        model = nn.SyncBatchNorm.convert_sync_batchnorm(model)
        return nn.parallel.DistributedDataParallel(model, device_ids=[ranks.local_rank])
    return nn.parallel.DistributedDataParallel(model)


class RankBatches(Sampler[list[int]]):
    """This rank's share of each global batch of one epoch's shuffle.

    The global batches are the ones a one-process run's shuffling DataLoader draws from a
    generator seeded with ``generator_seed`` (read off such a loader over the indices, so they
    follow torch's own use of the generator); each is split into ``world`` nearly equal
    consecutive parts, part ``rank`` here. A last global batch smaller than ``world`` is
    dropped (at most world - 1 samples an epoch)."""

    def __init__(self, n: int, batch_size: int, generator_seed: int, ranks: Ranks) -> None:
        self.n, self.batch_size, self.seed, self.ranks = n, batch_size, generator_seed, ranks

    def global_batches(self) -> Iterator[list[int]]:
        order = DataLoader(range(self.n), batch_size=self.batch_size, shuffle=True,
                           generator=torch.Generator().manual_seed(self.seed))
        for batch in order:
            if len(batch) >= self.ranks.world:
                yield batch.tolist()

    def __iter__(self) -> Iterator[list[int]]:
        for batch in self.global_batches():
            yield share(batch, self.ranks)

    def __len__(self) -> int:
        full, rest = divmod(self.n, self.batch_size)
        return full + (rest >= self.ranks.world and rest > 0)


def share(batch: list[int], ranks: Ranks) -> list[int]:
    """Rank ``ranks.rank``'s consecutive part of ``batch`` (parts differ in size by at most one)."""
    base, extra = divmod(len(batch), ranks.world)
    start = ranks.rank * base + min(ranks.rank, extra)
    return batch[start:start + base + (ranks.rank < extra)]


def loss_weight(local: int, ranks: Ranks) -> float:
    """What this rank's mean loss is multiplied by so that DDP's average of the ranks' gradients
    is the gradient of the whole global batch's mean loss: local x world / global."""
    if not ranks.distributed:
        return 1.0
    total = torch.tensor([float(local)])
    dist.all_reduce(total)
    return local * ranks.world / float(total)


def global_mean(total: float, count: int, ranks: Ranks) -> float:
    """The mean over every rank of a quantity summed to ``total`` over ``count`` samples here."""
    if not ranks.distributed:
        return total / max(count, 1)
    both = torch.tensor([total, float(count)], dtype=torch.float64)
    dist.all_reduce(both)
    return float(both[0] / max(float(both[1]), 1.0))


def gather_rows(rows: torch.Tensor, ranks: Ranks, n: int) -> torch.Tensor:
    """Every rank's ``rows`` (its share of n samples, indices rank, rank + world, ...) merged back
    into sample order on every rank: (n, ...)."""
    if not ranks.distributed:
        return rows
    most = -(-n // ranks.world)
    padded = torch.zeros((most, *rows.shape[1:]), dtype=rows.dtype)
    padded[: len(rows)] = rows
    parts = [torch.empty_like(padded) for _ in range(ranks.world)]
    dist.all_gather(parts, padded)
    out = torch.empty((n, *rows.shape[1:]), dtype=rows.dtype)
    for r, part in enumerate(parts):
        count = len(range(r, n, ranks.world))
        out[r::ranks.world] = part[:count]
    return out
