"""The training benchmark, all figures from one run on one device:

- training samples/s with the real data path (HDF5 -> DataLoader -> model) beside the same model
  fed synthetic tensors already in memory (the data path's cost is the gap);
- the epoch time of `--freeze-backbone` after its features are cached beside full fine-tuning,
  both per epoch of the same number of samples.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from torch.utils.data import DataLoader, TensorDataset

from depthnav.config import TrainConfig
from depthnav.learn.checkpoint import build_model
from depthnav.learn.data import DepthDataset, read_meta, targets_for
from depthnav.learn.model import DepthNavNet, loss_fn
from depthnav.learn.train import cached_features, pick_device


@dataclass
class TrainBench:
    device: str
    arch: str
    batch_size: int
    real_samples_per_s: float
    synthetic_samples_per_s: float
    frozen_samples_per_s: float
    feature_cache_samples_per_s: float
    epoch_samples: int

    @property
    def data_path_cost(self) -> float:
        return 1.0 - self.real_samples_per_s / self.synthetic_samples_per_s

    @property
    def full_epoch_s(self) -> float:
        return self.epoch_samples / self.real_samples_per_s

    @property
    def frozen_epoch_s(self) -> float:
        return self.epoch_samples / self.frozen_samples_per_s


def _rate(model: DepthNavNet, batches, optimizer: torch.optim.Optimizer, forward, device: torch.device,
          steps: int) -> float:
    """Training samples/s over ``steps`` batches after one warm-up batch."""
    model.train()
    amp = device.type == "cuda"
    seen, started = 0, 0.0
    for i, (x, y) in enumerate(itertools.islice(batches, steps + 1)):
        if i == 1:
            if device.type == "cuda":
                torch.cuda.synchronize()
            started, seen = time.perf_counter(), 0
        x, y = x.to(device, non_blocking=True), y.to(device, non_blocking=True)
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=amp):
            loss = loss_fn(forward(x), y, model.head_name)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        seen += len(y)
    if device.type == "cuda":
        torch.cuda.synchronize()
    return seen / (time.perf_counter() - started)


def run_benchmark(data: Path, arch: str = "alexnet", batch_size: int = 64, steps: int = 6,
                  device_name: str = "auto", num_workers: int = 1) -> TrainBench:
    cfg = TrainConfig(arch=arch, weights="none", batch_size=batch_size, device=device_name)  # type: ignore[arg-type]
    meta = read_meta(data, cfg.labels)
    device = pick_device(cfg.device)
    torch.manual_seed(0)
    model = build_model(cfg, meta.mean, meta.std, meta.valid_fraction, len(meta.angles), None).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    targets = targets_for(meta, cfg.head, cfg.tie_tolerance)
    real = DepthDataset(data, targets)
    need = batch_size * (steps + 1)
    loader = DataLoader(real, batch_size=batch_size, shuffle=True, num_workers=num_workers,
                        generator=torch.Generator().manual_seed(0), persistent_workers=False)
    real_rate = _rate(model, iter(loader), optimizer, model, device, steps)
    xs = torch.stack([real[i][0] for i in range(min(batch_size, len(real)))])
    ys = real.targets[: len(xs)]
    synthetic = itertools.repeat((xs, ys))
    synthetic_rate = _rate(model, synthetic, optimizer, model, device, steps)
    # Frozen backbone: cache features once, then train the neck and head on them.
    subset = torch.utils.data.Subset(real, range(min(len(real), need)))
    t0 = time.perf_counter()
    feats = cached_features(model, subset, 256, device, False, "")
    cache_rate = len(subset) / (time.perf_counter() - t0)
    frozen_opt = torch.optim.Adam([*model.neck.parameters(), *model.head.parameters()], lr=cfg.lr)
    cached = TensorDataset(feats, real.targets[: len(feats)])
    frozen_batches = itertools.cycle(DataLoader(cached, batch_size=batch_size, shuffle=True))
    frozen_rate = _rate(model, frozen_batches, frozen_opt, model.from_features, device, max(steps, 20))
    return TrainBench(device.type, arch, batch_size, real_rate, synthetic_rate, frozen_rate, cache_rate,
                      meta.n_samples)


def format_report(b: TrainBench) -> str:
    lines = [
        f"train benchmark: {b.arch}, batch {b.batch_size}, device {b.device}",
        f"  training samples/s, real data path (HDF5 + DataLoader): {b.real_samples_per_s:8.1f}",
        f"  training samples/s, synthetic tensors in memory:        {b.synthetic_samples_per_s:8.1f}",
        f"  data path cost: {100 * b.data_path_cost:.1f} % (target <= 5 %)",
    ]
    if b.arch == "alexnet":  # the compact network has no pretrained backbone to freeze
        lines += [f"  backbone feature caching (once): {b.feature_cache_samples_per_s:.1f} samples/s",
                  f"  epoch of {b.epoch_samples} samples: full fine-tuning {b.full_epoch_s:.1f} s, "
                  f"--freeze-backbone after caching {b.frozen_epoch_s:.2f} s "
                  f"({b.full_epoch_s / b.frozen_epoch_s:.0f}x faster; target >= 10x)"]
    return "\n".join(lines)
