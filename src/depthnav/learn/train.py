"""`depthnav train`: fine-tune a network on a generated dataset, evaluating after every epoch.

Runs are deterministic on the CPU: the initialisation, each epoch's shuffle (seeded by the run
seed and the epoch) and dropout (the CPU RNG state is checkpointed) are reproduced exactly, so a
resumed run ends with the same weights as an uninterrupted one. The stage sets the run up here and
runs its epochs; one epoch's passes are in :mod:`depthnav.learn.loop`, the run directory's
checkpoints and resume checks in :mod:`depthnav.learn.run_directory`.
"""

from __future__ import annotations

import math
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, TensorDataset

from depthnav.config import TrainConfig, load_config
from depthnav.config.noise import NoiseConfig, resolve_noise
from depthnav.errors import DepthnavError, Interrupted, interrupts_held, signal_name
from depthnav.learn.checkpoint import build_model
from depthnav.learn.data import (MIB, DatasetMeta, DepthDataset, check_compatible, images_nbytes, make_loader,
                                 read_meta, targets_for)
from depthnav.learn.distributed import RankBatches, Ranks, launched, start, stop, wrap
from depthnav.learn.head_metrics import head_metrics, training_prior
from depthnav.learn.loop import (epoch_loader, forward_module, peak_rss_mib, pick_device, shared_features,
                                 train_one_epoch, validate)
from depthnav.learn.model import DepthNavNet
from depthnav.learn.run_directory import (BEST, LAST, check_resume, check_resume_data, kept, payload,
                                          resume_checkpoint, write_pair)
from depthnav.learn.tensorboard_log import RunLogger
from depthnav.learn.weights import load_alexnet_weights
from depthnav.noise import SensorNoise
from depthnav.paths import OutputLock, aside, prepare_output, replace_directory


@dataclass
class TrainResult:
    out: Path
    epochs_run: int
    best_val_loss: float
    history: list[dict[str, Any]] = field(default_factory=list)
    """One record per epoch run: losses, throughput and the validation metrics."""


@dataclass
class _Run:
    """A training run once its inputs are checked and its model built: what its epochs use."""

    cfg: TrainConfig
    ranks: Ranks
    device: torch.device
    model: DepthNavNet
    optimizer: torch.optim.Optimizer
    train_meta: DatasetMeta
    val_meta: DatasetMeta
    run_dir: Path
    """Where the checkpoints go: ``out``, or ``OUT.new`` while an overwrite is under way."""
    data: Path
    val: Path
    forced: list[str]
    """Embodiment mismatches of ``val`` accepted with --force."""
    ckpt: dict[str, Any] | None
    """The checkpoint resumed from (None for a fresh run)."""

    @property
    def amp(self) -> bool:
        """bfloat16 autocast, on CUDA only."""
        return self.device.type == "cuda"


@dataclass
class _Data:
    """A run's training and validation samples, as its epochs read them."""

    train_set: Dataset
    val_set: Dataset
    val_targets: np.ndarray
    noise: NoiseConfig
    """The resolved training-image augmentation."""
    in_memory: bool
    dataset_bytes: int
    feature_seconds: float
    """Seconds spent caching the frozen backbone's features (0 without --freeze-backbone)."""


def train(cfg: TrainConfig, data: Path, val: Path, out: Path, resume: bool = False,
          overwrite: bool = False, progress: bool = True, force: bool = False) -> TrainResult:
    """Train ``cfg`` on ``data``, evaluate on ``val`` every epoch, checkpoint into ``out``.

    ``out`` is locked for the run (a second run on it is refused). An ``overwrite`` trains into
    ``OUT.new`` and replaces ``out`` only when the run is complete. ``force`` accepts a ``val``
    generated for another embodiment (warned, and recorded in the checkpoints' provenance). Under
    torchrun every rank trains and rank 0 alone locks, writes and prints
    (:mod:`depthnav.learn.distributed`)."""
    out = Path(out)
    if resume and overwrite:
        raise DepthnavError("--resume and --overwrite contradict each other; pass one of them")
    ranks = launched()
    try:
        if not ranks.main:
            return _train(cfg, data, val, out, resume, overwrite, False, force, ranks)
        return _train_locked(cfg, data, val, out, resume, overwrite, progress, force, ranks)
    finally:
        stop()


def _train_locked(cfg: TrainConfig, data: Path, val: Path, out: Path, resume: bool, overwrite: bool,
                  progress: bool, force: bool, ranks: Ranks) -> TrainResult:
    with OutputLock(out):
        replacing = overwrite and not resume and out.is_dir()
        existed = out.exists()
        try:
            return _train(cfg, data, val, out, resume, overwrite, progress, force, ranks)
        except KeyboardInterrupt as exc:
            with interrupts_held():  # a second Ctrl-C must not cut this line short
                raise Interrupted(kept(aside(out) if replacing else out, out), signal_name(exc)) from None
        except Exception as exc:
            killed = _loader_killed_by(exc) if isinstance(exc, RuntimeError) else None
            if killed is not None:
                with interrupts_held():  # a signal to the process group reached a loader worker first
                    raise Interrupted(kept(aside(out) if replacing else out, out), killed) from None
            if not resume:  # a fresh run that failed before its first checkpoint leaves nothing behind
                work = aside(out) if existed else out
                if work.is_dir() and not (work / LAST).is_file():
                    shutil.rmtree(work, ignore_errors=True)
            raise


def _loader_killed_by(exc: RuntimeError) -> str | None:
    """"SIGTERM" or "Ctrl-C" when ``exc`` is a DataLoader worker killed by that signal, else None."""
    text = str(exc)
    if "DataLoader worker" not in text or "killed by signal" not in text:
        return None
    return "Ctrl-C" if "Interrupt" in text else "SIGTERM"


def _train(cfg: TrainConfig, data: Path, val: Path, out: Path, resume: bool, overwrite: bool,
           progress: bool, force: bool = False, ranks: Ranks = Ranks()) -> TrainResult:
    cfg, train_meta, val_meta, forced, ckpt = _check_inputs(cfg, data, val, out, resume, force, ranks)
    device = pick_device(cfg.device)
    start(ranks, device)
    state = load_alexnet_weights(cfg.weights) if cfg.arch == "alexnet" and ckpt is None else None
    run_dir = out
    if ckpt is None and ranks.main:  # inputs checked first
        run_dir = prepare_output(out, overwrite=overwrite, directory=True, resumable=True, inputs=(data, val))
    if cfg.batch_size > train_meta.n_samples and ranks.main:
        print(f"warning: batch_size {cfg.batch_size} exceeds the {train_meta.n_samples} samples of {data}: each "
              "epoch is a single batch", file=sys.stderr)
    model, optimizer = _model_and_optimizer(cfg, train_meta, state, device, ckpt)
    run = _Run(cfg, ranks, device, model, optimizer, train_meta, val_meta, run_dir, data, val, forced, ckpt)
    sets = _load_data(run, progress)
    if ckpt is not None:
        torch.set_rng_state(ckpt["rng"])  # after feature caching, which draws no random numbers
    result = _epochs(run, sets, progress, out)
    if ranks.main:
        replace_directory(run_dir, out)
    return result


def _check_inputs(cfg: TrainConfig, data: Path, val: Path, out: Path, resume: bool, force: bool,
                  ranks: Ranks) -> tuple[TrainConfig, DatasetMeta, DatasetMeta, list[str], dict[str, Any] | None]:
    """The config to train (a resumed run's own), both files' metadata, the embodiment mismatches
    accepted with ``force`` (warned on rank 0) and the checkpoint resumed from."""
    cfg.validate()
    if cfg.batch_size < ranks.world:
        raise DepthnavError(f"batch_size {cfg.batch_size} is the global batch and must be at least the "
                            f"{ranks.world} training processes; raise --batch-size")
    train_meta, val_meta = read_meta(data, cfg.labels), read_meta(val, cfg.labels)
    forced = check_compatible(train_meta, val_meta, force)
    for line in forced if ranks.main else []:
        print(f"warning: {line}; trained anyway (--force, recorded in the checkpoints)", file=sys.stderr)
    ckpt = resume_checkpoint(out, resume)
    if ckpt is not None:
        cfg = check_resume(cfg, ckpt)
        check_resume_data(ckpt, train_meta)
    return cfg, train_meta, val_meta, forced, ckpt


def _model_and_optimizer(cfg: TrainConfig, meta: DatasetMeta, state: dict[str, torch.Tensor] | None,
                         device: torch.device, ckpt: dict[str, Any] | None
                         ) -> tuple[DepthNavNet, torch.optim.Optimizer]:
    """The network (seeded by the run seed; ``state``: initial AlexNet weights) and its Adam
    optimiser over what is trained (only the neck and head with a frozen backbone), both
    restored from ``ckpt`` on resume, at the config's learning rate."""
    torch.manual_seed(cfg.seed)
    model = build_model(cfg, meta.mean, meta.std, meta.valid_fraction, len(meta.angles), state).to(device)
    frozen = cfg.freeze_backbone
    trainable = [*model.neck.parameters(), *model.head.parameters()] if frozen else list(model.parameters())
    if frozen:
        for p in model.backbone.parameters():
            p.requires_grad_(False)
    optimizer = torch.optim.Adam(trainable, lr=cfg.lr, weight_decay=cfg.weight_decay)
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        for group in optimizer.param_groups:
            group["lr"] = cfg.lr
    return model, optimizer


def _load_data(run: _Run, progress: bool) -> _Data:
    """The samples: decompressed into memory when both files' images fit memory_budget_mb, else
    read batch by batch; the training images noisy when augmented; with a frozen backbone, the
    cached features instead of the images (each rank caches its share; every rank gets all)."""
    cfg, train_meta, val_meta = run.cfg, run.train_meta, run.val_meta
    train_targets = targets_for(train_meta, cfg.head, cfg.tie_tolerance)
    val_targets = targets_for(val_meta, cfg.head, cfg.tie_tolerance)
    dataset_bytes = images_nbytes(train_meta) + images_nbytes(val_meta)
    in_memory = dataset_bytes <= cfg.memory_budget_mb * MIB
    noise = resolve_noise(cfg.augment, "augment")
    augment = SensorNoise(noise, train_meta.embodiment.camera, "train/augment", cfg.seed) if noise.active else None
    train_set: Dataset = DepthDataset(train_meta.path, train_targets, in_memory, augment)
    val_set: Dataset = DepthDataset(val_meta.path, val_targets, in_memory)
    feature_seconds = 0.0
    if cfg.freeze_backbone:
        t0 = time.perf_counter()
        train_set = TensorDataset(shared_features(run.model, train_set, cfg, run.device, progress, run.ranks, "train"),
                                  train_set.targets)
        val_set = TensorDataset(shared_features(run.model, val_set, cfg, run.device, progress, run.ranks, "val"),
                                val_set.targets)
        feature_seconds = time.perf_counter() - t0
    return _Data(train_set, val_set, val_targets, noise, in_memory, dataset_bytes, feature_seconds)


def _epochs(run: _Run, sets: _Data, progress: bool, out: Path) -> TrainResult:
    """Every epoch not yet run: train on every rank; on rank 0 validate, log and checkpoint."""
    cfg, ranks, ckpt, frozen = run.cfg, run.ranks, run.ckpt, run.cfg.freeze_backbone
    val_loader = make_loader(sets.val_set, cfg.eval_batch_size, shuffle=False, num_workers=cfg.num_workers)
    meta = run.train_meta
    prior = training_prior(cfg.head, meta.distance, meta.angles, meta.threshold, cfg.tie_tolerance)
    start_epoch = int(ckpt["epoch"]) + 1 if ckpt is not None else 0
    best_loss = float(ckpt["best_val_loss"]) if ckpt is not None else math.inf
    best_epoch = int(ckpt.get("best_epoch", -1)) if ckpt is not None else -1
    steps_per_epoch = len(RankBatches(len(sets.train_set), cfg.batch_size, 0, ranks))  # one rank: ceil(n / batch)
    logger: Any = RunLogger(run.run_dir / "tb", cfg, steps_per_epoch, start_epoch) if ranks.main else _Silent()
    trainer = wrap(forward_module(run.model, frozen), ranks, run.device)
    result = TrainResult(out, 0, best_loss)
    try:
        for epoch in range(start_epoch, cfg.epochs):
            loader = epoch_loader(sets.train_set, cfg, epoch, ranks)
            t0 = time.perf_counter()
            train_loss = train_one_epoch(run.model, loader, run.optimizer, frozen, run.device, run.amp, epoch,
                                         steps_per_epoch, logger, progress, run.run_dir, trainer, ranks)
            epoch_seconds = time.perf_counter() - t0
            if not ranks.main:
                continue  # rank 0 validates and writes; the others go on to the next epoch
            record, outputs = _validate_epoch(run, sets, val_loader, epoch, train_loss, epoch_seconds)
            logger.epoch(record, outputs, run.val_meta, sets.val_targets)
            result.history.append(record)
            if record["val_loss"] < best_loss:
                best_loss, best_epoch = record["val_loss"], epoch
            _checkpoint(run, sets, prior, record, epoch, best_loss, best_epoch)
            result.epochs_run += 1
            result.best_val_loss = best_loss
    finally:
        logger.close(result)
        if ranks.main:
            for stale in run.run_dir.glob("*.tmp"):
                stale.unlink(missing_ok=True)
    return result


def _validate_epoch(run: _Run, sets: _Data, val_loader: DataLoader, epoch: int, train_loss: float,
                    epoch_seconds: float) -> tuple[dict[str, Any], np.ndarray]:
    """The epoch's record (losses, throughput, memory and the validation metrics) and the
    activated validation outputs."""
    cfg, val_meta = run.cfg, run.val_meta
    outputs, val_loss = validate(run.model, val_loader, cfg.freeze_backbone, run.device, run.amp)
    metrics = head_metrics(cfg.head, outputs, val_meta.distance, val_meta.angles, val_meta.threshold,
                           cfg.tie_tolerance)
    return {"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss,
            "samples_per_s": len(sets.train_set) / epoch_seconds, "epoch_seconds": epoch_seconds,
            "feature_cache_seconds": sets.feature_seconds, "lr": run.optimizer.param_groups[0]["lr"],
            "in_memory": sets.in_memory, "dataset_mib": sets.dataset_bytes / MIB, "peak_rss_mib": peak_rss_mib(),
            "metrics": metrics}, outputs


def _checkpoint(run: _Run, sets: _Data, prior: dict[str, Any], record: dict[str, Any], epoch: int,
                best_loss: float, best_epoch: int) -> None:
    """Write the epoch's ``last.pt`` (and ``best.pt`` when it is the best) into the run directory."""
    saved = payload(run.model, run.optimizer, run.cfg, epoch, best_loss, run.train_meta, prior, record, run.data,
                    sets.noise, run.forced)
    saved["best_epoch"] = best_epoch
    val_meta = run.val_meta
    saved["val_dataset"] = {"path": str(run.val), "seed": val_meta.seed, "split": val_meta.split,
                            "n_samples": val_meta.n_samples}
    write_pair(run.run_dir, saved)


class _Silent:
    """The TensorBoard logger of a rank other than 0: nothing is written."""

    def step(self, *args: Any) -> None:
        pass

    epoch = close = step


def run(config: Path | None, overrides: list[str], data: Path, val: Path, out: Path, resume: bool,
        overwrite: bool, force: bool = False) -> str:
    """`depthnav train`: load the config, train, and return the lines to print."""
    cfg = load_config(TrainConfig, config, overrides)
    result = train(cfg, data, val, out, resume=resume, overwrite=overwrite, force=force)
    if not launched().main:
        return ""  # rank 0 prints
    lines = []
    if result.history:
        last = result.history[-1]
        lines.append(f"trained {result.epochs_run} epochs: train loss {last['train_loss']:.4f}, val loss "
                     f"{last['val_loss']:.4f} (best {result.best_val_loss:.4f})")
        where = "decompressed into memory" if last["in_memory"] else "read from HDF5 (over memory_budget_mb)"
        lines.append(f"data: {last['dataset_mib']:.0f} MiB of images, {where}; peak resident memory "
                     f"{last['peak_rss_mib']:.0f} MiB; last epoch {last['samples_per_s']:.0f} samples/s")
    lines.append(f"checkpoints in {out} (best: {out / BEST}); TensorBoard: tensorboard --logdir {out / 'tb'}")
    return "\n".join(lines)
