"""The training loop's passes: one epoch of training (:func:`train_one_epoch`) over that epoch's
loader (:func:`epoch_loader`), the validation pass (:func:`validate`), the frozen backbone's
feature cache, and the device; shared by `depthnav train` (:mod:`depthnav.learn.train`) and its
benchmark (:mod:`depthnav.learn.bench_train`)."""

from __future__ import annotations

import math
import resource
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from depthnav.config import TrainConfig
from depthnav.errors import DepthnavError
from depthnav.learn.data import DepthDataset, make_loader
from depthnav.learn.distributed import RankBatches, Ranks, gather_rows, global_mean, loss_weight
from depthnav.learn.mixture import MixedDataset, Mixture, MixtureBatches
from depthnav.learn.model import DepthNavNet, loss_fn, scores
from depthnav.learn.run_directory import LAST
from depthnav.rng import epoch_seed


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far, MiB (Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def pick_device(choice: str) -> torch.device:
    """The torch device of ``--device`` (auto: CUDA when present, else the CPU)."""
    if choice not in ("auto", "cpu", "cuda"):
        raise DepthnavError(f"--device must be auto, cpu or cuda; got {choice!r}")
    if choice == "cuda" and not torch.cuda.is_available():
        raise DepthnavError("--device cuda was asked for but no CUDA device is available; use --device auto")
    if choice == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(choice)


def cached_features(model: DepthNavNet, dataset: Dataset, batch_size: int,
                    device: torch.device, progress: bool, desc: str) -> torch.Tensor:
    """Backbone features of every image (eval mode, no dropout): (N, F) float32 on the CPU."""
    loader = make_loader(dataset, batch_size, shuffle=False)
    out = []
    model.eval()
    with torch.no_grad():
        for depth, _ in tqdm(loader, desc=desc, unit="batch", disable=not progress, leave=False):
            out.append(model.features(depth.to(device)).float().cpu())
    return torch.cat(out)


def shared_features(model: DepthNavNet, dataset: Dataset, cfg: TrainConfig, device: torch.device,
                    progress: bool, ranks: Ranks, name: str) -> torch.Tensor:
    """Every image's backbone features, each rank computing every world-th image's."""
    mine = torch.utils.data.Subset(dataset, range(ranks.rank, len(dataset), ranks.world))
    features = cached_features(model, mine, cfg.eval_batch_size, device, progress, f"caching {name} features")
    return gather_rows(features, ranks, len(dataset))


class _FromFeatures(nn.Module):
    """The neck and head on cached backbone features, as a module (for DistributedDataParallel)."""

    def __init__(self, model: DepthNavNet) -> None:
        super().__init__()
        self.model = model

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.model.from_features(features)


def forward_module(model: DepthNavNet, frozen: bool) -> nn.Module:
    """What a batch goes through: the model, or (frozen) its neck and head on cached features."""
    return _FromFeatures(model) if frozen else model


def epoch_loader(train_set: Dataset, cfg: TrainConfig, epoch: int, ranks: Ranks,
                 mixture: Mixture | None = None) -> DataLoader:
    """The epoch's training batches: torch's shuffle seeded by the run seed and the epoch (under
    torchrun, this rank's share of the one-process run's batches), or with unequal file weights
    the ``mixture``'s draw from the same seed; each image's noise is drawn afresh each epoch."""
    seed = epoch_seed(cfg.seed, epoch)
    generator = torch.Generator().manual_seed(seed)
    if isinstance(train_set, (DepthDataset, MixedDataset)):
        train_set.epoch = epoch
    workers = 0 if cfg.freeze_backbone else cfg.num_workers
    if mixture is not None and not mixture.plain:
        return make_loader(train_set, cfg.batch_size, False, generator, workers,
                           batch_sampler=MixtureBatches(mixture, cfg.batch_size, seed, ranks))
    if ranks.distributed:
        return make_loader(train_set, cfg.batch_size, False, generator, workers,
                           batch_sampler=RankBatches(len(train_set), cfg.batch_size, epoch_seed(cfg.seed, epoch),
                                                     ranks))
    return make_loader(train_set, cfg.batch_size, shuffle=True, generator=generator, num_workers=workers)


def validate(model: DepthNavNet, loader: DataLoader, frozen: bool, device: torch.device,
             amp: bool) -> tuple[np.ndarray, float]:
    """Activated outputs for every sample of ``loader`` and the mean loss."""
    model.eval()
    forward = forward_module(model, frozen)
    outputs, total, count = [], 0.0, 0
    with torch.no_grad():
        for x, y in loader:
            x, y = x.to(device), y.to(device)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=amp):
                logits = forward(x)
            total += float(loss_fn(logits, y, model.head_name)) * len(y)
            count += len(y)
            outputs.append(scores(logits.float(), model.head_name).cpu().numpy())
    return np.concatenate(outputs), total / max(count, 1)


def train_one_epoch(model: DepthNavNet, loader: DataLoader, optimizer: torch.optim.Optimizer,
                    frozen: bool, device: torch.device, amp: bool, epoch: int, steps_per_epoch: int,
                    logger: Any, progress: bool, out: Path, forward: Callable[[torch.Tensor], torch.Tensor],
                    ranks: Ranks = Ranks(), lr_at: Callable[[int], float] | None = None) -> float:
    """One epoch through ``forward`` (the model, or its DistributedDataParallel wrapper); the mean
    training loss over every rank's samples. ``lr_at`` gives the learning rate of each global
    step (:func:`depthnav.learn.schedule.learning_rate`; None: the optimiser's own). A loss that
    is not finite stops the run with one line naming the last good checkpoint in ``out``."""
    model.train()
    if frozen:
        model.backbone.eval()
    total, count = 0.0, 0
    bar = tqdm(loader, desc=f"epoch {epoch}", unit="batch", disable=not progress, leave=False)
    started = time.perf_counter()
    with bar:  # closed before any error is printed
        for step, (x, y) in enumerate(bar):
            x, y = x.to(device, non_blocking=True), y.to(device, non_blocking=True)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=amp):
                logits = forward(x)
            loss = loss_fn(logits, y, model.head_name)
            value = loss.item()
            if not math.isfinite(value):
                kept = (f"the last good checkpoint is {out / LAST}; resume it with a lower --lr"
                        if (out / LAST).is_file() else "no epoch finished, so no checkpoint was kept; "
                        "retry with a lower --lr")
                raise DepthnavError(f"the loss became {value} at epoch {epoch} step {step}; training "
                                    f"stopped and {kept}")
            optimizer.zero_grad(set_to_none=True)
            (loss * loss_weight(len(y), ranks)).backward()  # 1 on one rank
            if lr_at is not None:
                for group in optimizer.param_groups:
                    group["lr"] = lr_at(epoch * steps_per_epoch + step)
            optimizer.step()
            total += value * len(y)
            count += len(y)
            rate = count / max(time.perf_counter() - started, 1e-9)
            bar.set_postfix(loss=f"{total / count:.4f}", samples_s=f"{rate:.0f}")
            logger.step(epoch * steps_per_epoch + step, value)
    return global_mean(total, count, ranks)
