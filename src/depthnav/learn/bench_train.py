"""The training benchmark, all figures from one run on one device:

- training samples/s with the real data path (HDF5 -> DataLoader -> model, the images
  decompressed into memory first when they fit `train`'s memory_budget_mb, as `train` does)
  beside the same model fed synthetic tensors already in memory (the data path's cost is the gap);
- the epoch time of `--freeze-backbone` after its features are cached beside full fine-tuning,
  both per epoch of the same number of samples.
"""

from __future__ import annotations

import itertools
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from torch.utils.data import DataLoader, TensorDataset

from depthnav.bench_targets import Target, require_arch, require_count
from depthnav.config import GenerateConfig, TrainConfig, load_config
from depthnav.generate.stage import generate
from depthnav.learn.checkpoint import build_model
from depthnav.learn.data import MIB, DepthDataset, images_nbytes, make_loader, read_meta, targets_for
from depthnav.learn.model import DepthNavNet, loss_fn
from depthnav.learn.train import cached_features, pick_device

BENCH_DATASET_SAMPLES = 600
"""Size of the dataset made for the benchmark when none is given."""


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
    in_memory: bool = False
    """Whether the real data path held the images decompressed in memory, as `train` does when
    they fit its memory_budget_mb (else it read each batch from the HDF5 file)."""

    @property
    def data_path_cost(self) -> float:
        return 1.0 - self.real_samples_per_s / self.synthetic_samples_per_s

    @property
    def full_epoch_s(self) -> float:
        return self.epoch_samples / self.real_samples_per_s

    @property
    def frozen_epoch_s(self) -> float:
        return self.epoch_samples / self.frozen_samples_per_s

    def targets(self) -> list[Target]:
        """The real data path costs little; for AlexNet, a cached frozen backbone is much faster
        (the compact network has no pretrained backbone to freeze)."""
        found = [Target("data path cost", 100 * self.data_path_cost, "<=", 5.0, " %", digits=1)]
        if self.arch == "alexnet":
            found.append(Target("--freeze-backbone epoch speed-up", self.full_epoch_s / self.frozen_epoch_s,
                                ">=", 10.0, "x", digits=1))
        return found


def _check_args(arch: str, batch_size: int, steps: int) -> None:
    require_arch(arch)
    require_count("batch-size", batch_size)
    require_count("steps", steps)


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
    """All the figures of one run on the dataset ``data``."""
    _check_args(arch, batch_size, steps)
    cfg = TrainConfig(arch=arch, weights="none", batch_size=batch_size, device=device_name)  # type: ignore[arg-type]
    meta = read_meta(data, cfg.labels)
    device = pick_device(cfg.device)
    torch.manual_seed(0)
    model = build_model(cfg, meta.mean, meta.std, meta.valid_fraction, len(meta.angles), None).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    targets = targets_for(meta, cfg.head, cfg.tie_tolerance)
    in_memory = images_nbytes(meta) <= cfg.memory_budget_mb * MIB  # the choice `train` makes
    real = DepthDataset(data, targets, in_memory)
    need = batch_size * (steps + 1)
    loader = make_loader(real, batch_size, shuffle=True, generator=torch.Generator().manual_seed(0),
                         num_workers=num_workers)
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
                      meta.n_samples, in_memory)


def run_on_dataset(data: Path | None, arch: str = "alexnet", batch_size: int = 64, steps: int = 6,
                   device_name: str = "auto") -> TrainBench:
    """`depthnav bench train`: :func:`run_benchmark` on ``data``, or, when it is None, on a
    dataset of the default world made (2 workers) in a temporary directory and removed after."""
    _check_args(arch, batch_size, steps)
    if data is not None:
        return run_benchmark(data, arch, batch_size, steps, device_name)
    with tempfile.TemporaryDirectory() as tmp:
        made = Path(tmp) / "bench.h5"
        generate(load_config(GenerateConfig, None, [f"samples={BENCH_DATASET_SAMPLES}"]), made, workers=2,
                 progress=False)
        return run_benchmark(made, arch, batch_size, steps, device_name)


def format_report(b: TrainBench) -> str:
    source = "images decompressed into memory" if b.in_memory else "images read from HDF5"
    lines = [
        f"train benchmark: {b.arch}, batch {b.batch_size}, device {b.device}, {source}",
        f"  training samples/s, real data path (HDF5 + DataLoader): {b.real_samples_per_s:8.1f}",
        f"  training samples/s, synthetic tensors in memory:        {b.synthetic_samples_per_s:8.1f}",
    ]
    if b.arch == "alexnet":  # the compact network has no pretrained backbone to freeze
        lines += [f"  backbone feature caching (once): {b.feature_cache_samples_per_s:.1f} samples/s",
                  f"  epoch of {b.epoch_samples} samples: full fine-tuning {b.full_epoch_s:.1f} s, "
                  f"--freeze-backbone after caching {b.frozen_epoch_s:.2f} s"]
    lines += [f"  {t.line()}" for t in b.targets()]
    return "\n".join(lines)
