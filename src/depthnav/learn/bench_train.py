"""The training benchmark, all figures from one run on one device:

- training samples/s with the real data path (HDF5 -> DataLoader -> model, the images
  decompressed into memory first when they fit `train`'s memory_budget_mb, as `train` does)
  beside the same model fed synthetic tensors already in memory (the data path's cost is the gap);
- the epoch time of `--freeze-backbone` after its features are cached beside full fine-tuning,
  both per epoch of the same number of samples;
- the CPU time of `--augment kinect` drawing one batch's noise beside one training step.
"""

from __future__ import annotations

import itertools
import statistics
import tempfile
import time
from typing import Iterator
from dataclasses import dataclass
from pathlib import Path

import torch
from torch.utils.data import DataLoader, TensorDataset

from depthnav.bench_targets import Target, require_arch, require_count
from depthnav.errors import DepthnavError
from depthnav.config import GenerateConfig, TrainConfig, load_config
from depthnav.config.noise import PRESETS
from depthnav.generate.stage import generate
from depthnav.learn.checkpoint import build_model
from depthnav.learn.data import MIB, DepthDataset, images_nbytes, make_loader, read_meta, targets_for
from depthnav.learn.model import DepthNavNet, loss_fn
from depthnav.learn.loop import cached_features, peak_rss_mib, pick_device
from depthnav.noise import SensorNoise
from depthnav.rng import epoch_seed

BENCH_DATASET_SAMPLES = 600
"""Size of the dataset made for the benchmark when none is given."""


@dataclass
class TrainBench:
    device: str
    arch: str
    batch_size: int
    threads: int
    """torch intra-op threads, as a `depthnav train` run in this process would use."""
    real_samples_per_s: float
    """Median over the rounds of the real data path's steady-state rate."""
    synthetic_samples_per_s: float
    """Median over the rounds of the same model fed one batch already in memory."""
    frozen_samples_per_s: float
    feature_cache_samples_per_s: float
    epoch_samples: int
    load_seconds: float = 0.0
    """Time to decompress the images into memory: the first epoch's extra cost."""
    in_memory: bool = False
    """Whether the real data path held the images decompressed in memory, as `train` does when
    they fit its memory_budget_mb (else it read each batch from the HDF5 file)."""
    dataset_mib: float = 0.0
    peak_rss_mib: float = 0.0
    augment_seconds_per_batch: float = 0.0
    """CPU seconds of `train --augment kinect` drawing one batch's noise (median of the rounds)."""
    augment_wall_seconds_per_batch: float = 0.0
    """Wall seconds of the same (less than the CPU seconds where the batch's images are spread
    over threads: see :func:`depthnav.noise.noise_threads`)."""

    @property
    def step_seconds(self) -> float:
        """One training step on a batch held in memory, seconds."""
        return self.batch_size / self.synthetic_samples_per_s

    @property
    def augment_cost(self) -> float:
        """The kinect augmentation's CPU time over one training step."""
        return self.augment_seconds_per_batch / self.step_seconds

    @property
    def data_path_cost(self) -> float:
        return 1.0 - self.real_samples_per_s / self.synthetic_samples_per_s

    @property
    def full_epoch_s(self) -> float:
        return self.epoch_samples / self.real_samples_per_s

    @property
    def frozen_epoch_s(self) -> float:
        return self.epoch_samples / self.frozen_samples_per_s

    def run_ratio(self, epochs: int = 35) -> float:
        """Projected time of an ``epochs``-epoch run on the real data path (the load included)
        over the same run on tensors in memory, from the steady-state rates."""
        in_memory = epochs * self.epoch_samples / self.synthetic_samples_per_s
        return (self.load_seconds + epochs * self.full_epoch_s) / in_memory

    def targets(self) -> list[Target]:
        """The real data path costs little; for AlexNet, a cached frozen backbone is much faster
        (the compact network has no pretrained backbone to freeze)."""
        found = [Target("data path cost", 100 * self.data_path_cost, "<=", 5.0, " %", digits=1),
                 Target("35-epoch run, real / in-memory tensors (projected)", self.run_ratio(), "<=", 1.1,
                        "x", digits=2)]
        if self.arch != "alexnet":  # the compact family, for which the noise pass is a large share
            found.append(Target("kinect augmentation / training step", 100 * self.augment_cost, "<=", 10.0, " %",
                                digits=1))
        if self.arch == "alexnet":
            found.append(Target("--freeze-backbone epoch speed-up", self.full_epoch_s / self.frozen_epoch_s,
                                ">=", 10.0, "x", digits=1))
        return found


def _check_args(arch: str, batch_size: int, steps: int) -> None:
    require_arch(arch)
    require_count("batch-size", batch_size)
    require_count("steps", steps)


def _rate(model: DepthNavNet, batches, optimizer: torch.optim.Optimizer, forward, device: torch.device,
          steps: int, warm_up: int = 1) -> float:
    """Training samples/s over ``steps`` batches after ``warm_up`` untimed ones."""
    model.train()
    amp = device.type == "cuda"
    seen, started = 0, time.perf_counter()
    for i, (x, y) in enumerate(itertools.islice(batches, steps + warm_up)):
        if i == warm_up:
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


def _epochs(dataset: DepthDataset, cfg: TrainConfig) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
    """Batches exactly as `train` draws them: its loader, its per-epoch seeds, epoch after epoch."""
    for epoch in itertools.count():
        generator = torch.Generator().manual_seed(epoch_seed(cfg.seed, epoch))
        yield from make_loader(dataset, cfg.batch_size, shuffle=True, generator=generator,
                               num_workers=cfg.num_workers)


def run_benchmark(data: Path, arch: str = "alexnet", batch_size: int = 64, steps: int = 20,
                  device_name: str = "auto", rounds: int = 3) -> TrainBench:
    """All the figures of one run on the dataset ``data``.

    The real path is `train`'s own (its config defaults, loader, seeds and thread count); it and
    the in-memory baseline are measured in alternating rounds of ``steps`` batches each, after a
    common warm-up, and the medians are reported, so a burst of load on a shared machine hits
    both rather than one."""
    _check_args(arch, batch_size, steps)
    require_count("rounds", rounds)
    cfg = TrainConfig(arch=arch, weights="none", batch_size=batch_size, device=device_name)  # type: ignore[arg-type]
    meta = read_meta(data, cfg.labels)
    if batch_size > meta.n_samples:
        raise DepthnavError(f"--batch-size {batch_size} is larger than {data} ({meta.n_samples} samples): every "
                            "batch would repeat images; lower --batch-size or generate a larger file")
    device = pick_device(cfg.device)
    torch.manual_seed(0)
    model = build_model(cfg, meta.mean, meta.std, meta.valid_fraction, len(meta.angles), None).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    targets = targets_for(meta, cfg.head, cfg.tie_tolerance)
    in_memory = images_nbytes(meta) <= cfg.memory_budget_mb * MIB  # the choice `train` makes
    t0 = time.perf_counter()
    real = DepthDataset(data, targets, in_memory)
    load_seconds = time.perf_counter() - t0
    batches = _epochs(real, cfg)
    xs, ys = real.__getitems__(list(range(min(batch_size, len(real)))))
    synthetic = itertools.repeat((xs, ys))
    _rate(model, synthetic, optimizer, model, device, 2, warm_up=1)  # kernels chosen, memory allocated
    noise = SensorNoise(PRESETS["kinect"], meta.embodiment.camera, "train/augment", cfg.seed)
    images = xs.numpy()
    noise.batch(images[:1], [(0, 0)])  # compiled once before timing
    real_rates, synthetic_rates, augment, augment_wall = [], [], [], []
    for r in range(rounds):
        real_rates.append(_rate(model, batches, optimizer, model, device, steps))
        synthetic_rates.append(_rate(model, synthetic, optimizer, model, device, steps))
        t0, w0 = time.process_time(), time.perf_counter()  # CPU time: what the augmentation takes from training
        noise.batch(images, [(r, i) for i in range(len(images))])
        augment.append(time.process_time() - t0)
        augment_wall.append(time.perf_counter() - w0)
    # Frozen backbone: cache features once, then train the neck and head on them.
    need = batch_size * (steps + 1)
    subset = torch.utils.data.Subset(real, range(min(len(real), need)))
    t0 = time.perf_counter()
    feats = cached_features(model, subset, 256, device, False, "")
    cache_rate = len(subset) / (time.perf_counter() - t0)
    frozen_opt = torch.optim.Adam([*model.neck.parameters(), *model.head.parameters()], lr=cfg.lr)
    cached = TensorDataset(feats, real.targets[: len(feats)])
    frozen_batches = itertools.cycle(DataLoader(cached, batch_size=batch_size, shuffle=True))
    frozen_rate = _rate(model, frozen_batches, frozen_opt, model.from_features, device, max(steps, 20))
    return TrainBench(device.type, arch, batch_size, torch.get_num_threads(), statistics.median(real_rates),
                      statistics.median(synthetic_rates), frozen_rate, cache_rate, meta.n_samples, load_seconds,
                      in_memory, images_nbytes(meta) / MIB, peak_rss_mib(), statistics.median(augment),
                      statistics.median(augment_wall))


def run_on_dataset(data: Path | None, arch: str = "alexnet", batch_size: int = 64, steps: int = 20,
                   device_name: str = "auto") -> TrainBench:
    """`depthnav bench train`: :func:`run_benchmark` on ``data``, or, when it is None, on a
    dataset of the default generation config made (2 workers) in a temporary directory and removed after."""
    _check_args(arch, batch_size, steps)
    if data is not None:
        return run_benchmark(data, arch, batch_size, steps, device_name)
    with tempfile.TemporaryDirectory() as tmp:
        made = Path(tmp) / "bench.h5"
        generate(load_config(GenerateConfig, None, [f"samples={BENCH_DATASET_SAMPLES}"]), made, workers=2,
                 progress=False)
        return run_benchmark(made, arch, batch_size, steps, device_name)


def format_report(b: TrainBench) -> str:
    source = (f"images decompressed into memory ({b.load_seconds:.1f} s, the first epoch's extra cost)"
              if b.in_memory else "images read from HDF5 batch by batch")
    lines = [
        f"train benchmark: {b.arch}, batch {b.batch_size}, device {b.device}, {b.threads} threads, "
        f"{b.epoch_samples} samples ({b.dataset_mib:.0f} MiB of images), {source}",
        f"  training samples/s, real data path (train's loader):  {b.real_samples_per_s:8.1f}",
        f"  training samples/s, one batch held in memory:        {b.synthetic_samples_per_s:8.1f}",
        f"  peak resident memory {b.peak_rss_mib:.0f} MiB beside {b.dataset_mib:.0f} MiB of images",
        f"  --augment kinect: {1000 * b.augment_seconds_per_batch:.1f} ms CPU "
        f"({1000 * b.augment_wall_seconds_per_batch:.1f} ms wall) per batch, "
        f"{1000 * b.augment_seconds_per_batch / b.batch_size:.3f} ms CPU "
        f"({1000 * b.augment_wall_seconds_per_batch / b.batch_size:.3f} ms wall) per image, beside a "
        f"{1000 * b.step_seconds:.1f} ms training step",
    ]
    if b.arch == "alexnet":  # the compact network has no pretrained backbone to freeze
        lines += [f"  backbone feature caching (once): {b.feature_cache_samples_per_s:.1f} samples/s",
                  f"  epoch of {b.epoch_samples} samples: full fine-tuning {b.full_epoch_s:.1f} s, "
                  f"--freeze-backbone after caching {b.frozen_epoch_s:.2f} s"]
    lines += [f"  {t.line()}" for t in b.targets()]
    return "\n".join(lines)
