"""`depthnav train`: fine-tune a network on generated datasets, evaluating after every epoch.

One or several training files (mixed by per-file weights, :mod:`depthnav.learn.mixture`) and
one or several held-out files, each validated every epoch (the first chooses ``best.pt``).
Runs are deterministic on the CPU: the initialisation, each epoch's shuffle (seeded by the run
seed and the epoch), the learning rate (a function of the step, :mod:`depthnav.learn.schedule`)
and dropout (the CPU RNG state is checkpointed) are reproduced exactly, so a resumed run ends
with the same weights as an uninterrupted one. The stage sets the run up here and runs its
epochs; its inputs are checked in :mod:`depthnav.learn.inputs`, one epoch's passes are in
:mod:`depthnav.learn.loop`, the run directory's checkpoints and resume checks in
:mod:`depthnav.learn.run_directory`.
"""

from __future__ import annotations

import math
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, TensorDataset

from depthnav.config import TrainConfig, load_config
from depthnav.config.noise import NoiseConfig, resolve_noise
from depthnav.errors import DepthnavError, Interrupted, interrupts_held, signal_name
from depthnav.learn.checkpoint import build_model
from depthnav.learn.data import MIB, DatasetMeta, DepthDataset, images_nbytes, make_loader, targets_for
from depthnav.learn.distributed import Ranks, launched, start, stop, wrap
from depthnav.learn.head_metrics import head_metrics, main_metrics_line, training_prior
from depthnav.learn.inputs import TrainInputs, as_paths, check_inputs, few_steps_warning
from depthnav.learn.loop import (epoch_loader, forward_module, peak_rss_mib, pick_device, shared_features,
                                 train_one_epoch, validate)
from depthnav.learn.mixture import MixedDataset, file_records, parse_weights
from depthnav.learn.model import DepthNavNet
from depthnav.learn.run_directory import BEST, LAST, augment_files, dataset_records, kept, payload, write_pair
from depthnav.learn.schedule import learning_rate, total_steps
from depthnav.learn.tensorboard_log import RunLogger
from depthnav.learn.weights import load_alexnet_weights
from depthnav.noise import SensorNoise
from depthnav.paths import OutputLock, aside, prepare_output, replace_directory
from depthnav.settings_files import FileRecord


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

    inputs: TrainInputs
    ranks: Ranks
    device: torch.device
    model: DepthNavNet
    optimizer: torch.optim.Optimizer
    run_dir: Path
    """Where the checkpoints go: ``out``, or ``OUT.new`` while an overwrite is under way."""

    @property
    def cfg(self) -> TrainConfig:
        return self.inputs.cfg

    @property
    def ckpt(self) -> dict[str, Any] | None:
        return self.inputs.ckpt

    @property
    def amp(self) -> bool:
        """bfloat16 autocast, on CUDA only."""
        return self.device.type == "cuda"


@dataclass
class _Data:
    """A run's training and validation samples, as its epochs read them."""

    train_set: Dataset
    val_sets: list[Dataset]
    """One per --val file, in order."""
    val_targets: list[np.ndarray]
    noise: NoiseConfig
    """The resolved training-image augmentation."""
    settings: dict[str, FileRecord]
    """The settings files read (the --augment file), hashed when they were read."""
    in_memory: bool
    dataset_bytes: int
    feature_seconds: float
    """Seconds spent caching the frozen backbone's features (0 without --freeze-backbone)."""


@dataclass
class _Files:
    """The files a run was asked to read."""

    data: list[Path]
    val: list[Path]
    weights: list[float] | None
    """One per ``data`` file (None: all 1)."""


def train(cfg: TrainConfig, data: Path | Sequence[Path], val: Path | Sequence[Path], out: Path,
          resume: bool = False, overwrite: bool = False, progress: bool = True, force: bool = False,
          weights: Sequence[float] | None = None) -> TrainResult:
    """Train ``cfg`` on ``data`` (one file or several, mixed by ``weights``: one per file,
    default all 1, see :mod:`depthnav.learn.mixture`), evaluate on each ``val`` file every epoch
    (the first chooses ``best.pt``), checkpoint into ``out``.

    ``out`` is locked for the run (a second run on it is refused). An ``overwrite`` trains into
    ``OUT.new`` and replaces ``out`` only when the run is complete. ``force`` accepts a ``val``
    generated for another embodiment (warned, and recorded in the checkpoints' provenance). Under
    torchrun every rank trains and rank 0 alone locks, writes and prints
    (:mod:`depthnav.learn.distributed`)."""
    out = Path(out)
    if resume and overwrite:
        raise DepthnavError("--resume and --overwrite contradict each other; pass one of them")
    files = _Files(as_paths(data, "--data"), as_paths(val, "--val"), None if weights is None else list(weights))
    ranks = launched()
    try:
        if not ranks.main:
            return _train(cfg, files, out, resume, overwrite, False, force, ranks)
        return _train_locked(cfg, files, out, resume, overwrite, progress, force, ranks)
    finally:
        stop()


def _train_locked(cfg: TrainConfig, files: _Files, out: Path, resume: bool, overwrite: bool,
                  progress: bool, force: bool, ranks: Ranks) -> TrainResult:
    with OutputLock(out):
        replacing = overwrite and not resume and out.is_dir()
        existed = out.exists()
        try:
            return _train(cfg, files, out, resume, overwrite, progress, force, ranks)
        except KeyboardInterrupt as exc:
            with interrupts_held():  # a second Ctrl-C must not cut this line short
                raise Interrupted(kept(aside(out) if replacing else out, out, cfg.epochs), signal_name(exc)) from None
        except Exception as exc:
            killed = _loader_killed_by(exc) if isinstance(exc, RuntimeError) else None
            if killed is not None:
                with interrupts_held():  # a signal to the process group reached a loader worker first
                    raise Interrupted(kept(aside(out) if replacing else out, out, cfg.epochs), killed) from None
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


def _train(cfg: TrainConfig, files: _Files, out: Path, resume: bool, overwrite: bool,
           progress: bool, force: bool = False, ranks: Ranks = Ranks()) -> TrainResult:
    inputs = check_inputs(cfg, files.data, files.val, out, resume, force, ranks, files.weights)
    cfg, ckpt, mixture = inputs.cfg, inputs.ckpt, inputs.mixture
    device = pick_device(cfg.device)
    start(ranks, device)
    state = load_alexnet_weights(cfg.weights) if cfg.arch == "alexnet" and ckpt is None else None
    run_dir = out
    if ckpt is None and ranks.main:  # inputs checked first
        run_dir = prepare_output(out, overwrite=overwrite, directory=True, resumable=True,
                                 inputs=(*files.data, *files.val))
    if cfg.batch_size > mixture.epoch_samples and ranks.main:
        where = files.data[0] if len(files.data) == 1 else "the --data files"
        print(f"warning: batch_size {cfg.batch_size} exceeds the {mixture.epoch_samples} samples of {where}: each "
              "epoch is a single batch", file=sys.stderr)
    warning = few_steps_warning(cfg, mixture, ranks) if ckpt is None and ranks.main else None
    if warning is not None:
        print(warning, file=sys.stderr)
    model, optimizer = _model_and_optimizer(cfg, inputs.train_meta, state, device, ckpt)
    run = _Run(inputs, ranks, device, model, optimizer, run_dir)
    sets = _load_data(run, progress)
    if ckpt is not None:
        torch.set_rng_state(ckpt["rng"])  # after feature caching, which draws no random numbers
    result = _epochs(run, sets, progress, out)
    if ranks.main:
        replace_directory(run_dir, out)
    return result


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
    """The samples: decompressed into memory when every file's images fit memory_budget_mb, else
    read batch by batch; several training files as one :class:`MixedDataset`; the training
    images noisy when augmented; with a frozen backbone, the cached features instead of the
    images (each rank caches its share; every rank gets all)."""
    cfg, metas, val_metas = run.cfg, run.inputs.train_metas, run.inputs.val_metas
    val_targets = [targets_for(meta, cfg.head, cfg.tie_tolerance) for meta in val_metas]
    dataset_bytes = sum(images_nbytes(meta) for meta in [*metas, *val_metas])
    in_memory = dataset_bytes <= cfg.memory_budget_mb * MIB
    settings, noise = augment_files(cfg.augment), resolve_noise(cfg.augment, "augment")
    augment = SensorNoise(noise, metas[0].embodiment.camera, "train/augment", cfg.seed) if noise.active else None
    parts = [DepthDataset(meta.path, targets_for(meta, cfg.head, cfg.tie_tolerance), in_memory,
                          augment if len(metas) == 1 else None) for meta in metas]
    train_set: Dataset = parts[0] if len(parts) == 1 else MixedDataset(parts, augment)
    val_sets: list[Dataset] = [DepthDataset(meta.path, targets, in_memory) for meta, targets in zip(val_metas, val_targets)]
    feature_seconds = 0.0
    if cfg.freeze_backbone:
        t0 = time.perf_counter()
        train_set, *val_sets = [
            TensorDataset(shared_features(run.model, dataset, cfg, run.device, progress, run.ranks, name),
                          dataset.targets)
            for dataset, name in [(train_set, "train"), *((v, "val") for v in val_sets)]]
        feature_seconds = time.perf_counter() - t0
    return _Data(train_set, val_sets, val_targets, noise, settings, in_memory, dataset_bytes, feature_seconds)


def _epochs(run: _Run, sets: _Data, progress: bool, out: Path) -> TrainResult:
    """Every epoch not yet run: train on every rank; on rank 0 validate, log and checkpoint."""
    cfg, ranks, ckpt, frozen, mixture = run.cfg, run.ranks, run.ckpt, run.cfg.freeze_backbone, run.inputs.mixture
    val_loaders = [make_loader(v, cfg.eval_batch_size, shuffle=False, num_workers=cfg.num_workers)
                   for v in sets.val_sets]
    meta = run.inputs.train_meta
    prior = training_prior(cfg.head, meta.distance, meta.angles, meta.threshold, cfg.tie_tolerance)
    start_epoch = int(ckpt["epoch"]) + 1 if ckpt is not None else 0
    best_loss = float(ckpt["best_val_loss"]) if ckpt is not None else math.inf
    best_epoch = int(ckpt.get("best_epoch", -1)) if ckpt is not None else -1
    steps_per_epoch = mixture.steps(cfg.batch_size, ranks)  # one rank: ceil(epoch samples / batch)
    steps = total_steps(cfg, steps_per_epoch)
    logger: Any = RunLogger(run.run_dir / "tb", cfg, steps_per_epoch, start_epoch) if ranks.main else _Silent()
    trainer = wrap(forward_module(run.model, frozen), ranks, run.device)
    result = TrainResult(out, 0, best_loss)
    try:
        for epoch in range(start_epoch, cfg.epochs):
            loader = epoch_loader(sets.train_set, cfg, epoch, ranks, mixture)
            t0 = time.perf_counter()
            train_loss = train_one_epoch(run.model, loader, run.optimizer, frozen, run.device, run.amp, epoch,
                                         steps_per_epoch, logger, progress, run.run_dir, trainer, ranks,
                                         lambda step: learning_rate(cfg, step, steps))
            epoch_seconds = time.perf_counter() - t0
            if not ranks.main:
                continue  # rank 0 validates and writes; the others go on to the next epoch
            record, outputs = _validate_epoch(run, sets, val_loaders, epoch, train_loss, epoch_seconds)
            logger.epoch(record, outputs, run.inputs.val_metas[0], sets.val_targets[0])
            result.history.append(record)
            if record["val_loss"] < best_loss:
                best_loss, best_epoch = record["val_loss"], epoch
            schedule = {"lr_schedule": cfg.lr_schedule, "warmup_steps": cfg.warmup_steps, "total_steps": steps,
                        "step": (epoch + 1) * steps_per_epoch}
            _checkpoint(run, sets, prior, record, epoch, best_loss, best_epoch, schedule)
            result.epochs_run += 1
            result.best_val_loss = best_loss
    finally:
        logger.close(result)
        if ranks.main:
            for stale in run.run_dir.glob("*.tmp"):
                stale.unlink(missing_ok=True)
    return result


def _validate_epoch(run: _Run, sets: _Data, val_loaders: list[DataLoader], epoch: int, train_loss: float,
                    epoch_seconds: float) -> tuple[dict[str, Any], np.ndarray]:
    """The epoch's record (losses, throughput, memory, the first held-out file's loss and
    metrics, and ``val_by_file``: every held-out file's, by path) and the first file's activated
    validation outputs."""
    cfg = run.cfg
    by_file: dict[str, dict[str, Any]] = {}
    first: np.ndarray | None = None
    for meta, loader in zip(run.inputs.val_metas, val_loaders):
        outputs, val_loss = validate(run.model, loader, cfg.freeze_backbone, run.device, run.amp)
        metrics = head_metrics(cfg.head, outputs, meta.distance, meta.angles, meta.threshold, cfg.tie_tolerance)
        by_file[str(meta.path)] = {"val_loss": val_loss, "metrics": metrics}
        first = outputs if first is None else first
    assert first is not None  # at least one --val file
    main = by_file[str(run.inputs.val_metas[0].path)]
    return {"epoch": epoch, "train_loss": train_loss, "val_loss": main["val_loss"],
            "samples_per_s": run.inputs.mixture.epoch_samples / epoch_seconds, "epoch_seconds": epoch_seconds,
            "feature_cache_seconds": sets.feature_seconds, "lr": run.optimizer.param_groups[0]["lr"],
            "in_memory": sets.in_memory, "dataset_mib": sets.dataset_bytes / MIB, "peak_rss_mib": peak_rss_mib(),
            "metrics": main["metrics"], "val_by_file": by_file}, first


def _checkpoint(run: _Run, sets: _Data, prior: dict[str, Any], record: dict[str, Any], epoch: int,
                best_loss: float, best_epoch: int, schedule: dict[str, Any]) -> None:
    """Write the epoch's ``last.pt`` (and ``best.pt`` when it is the best) into the run directory."""
    inputs = run.inputs
    files = dataset_records(file_records(inputs.train_metas, list(inputs.mixture.weights)), inputs.train_metas)
    saved = payload(run.model, run.optimizer, run.cfg, epoch, best_loss, inputs.train_meta, prior, record, files,
                    sets.noise, inputs.forced, sets.settings)
    saved["best_epoch"] = best_epoch
    saved["schedule"] = schedule
    held_out = dataset_records([{"path": str(m.path), "seed": m.seed, "split": m.split, "n_samples": m.n_samples}
                                for m in inputs.val_metas], inputs.val_metas)
    saved["val_dataset"], saved["val_datasets"] = held_out[0], held_out
    write_pair(run.run_dir, saved)


class _Silent:
    """The TensorBoard logger of a rank other than 0: nothing is written."""

    def step(self, *args: Any) -> None:
        pass

    epoch = close = step


def run(config: Path | None, overrides: list[str], data: Path | list[Path], val: Path | list[Path], out: Path,
        resume: bool, overwrite: bool, force: bool = False, data_weights: str | None = None) -> str:
    """`depthnav train`: load the config, train, and return the lines to print (``data_weights``:
    the --data-weights text, "1,0.5")."""
    cfg = load_config(TrainConfig, config, overrides)
    result = train(cfg, data, val, out, resume=resume, overwrite=overwrite, force=force,
                   weights=parse_weights(data_weights))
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
        lines.append(f"held-out metrics of the last epoch ({cfg.head}):")
        lines += [f"  {path}: {main_metrics_line(cfg.head, entry['metrics'])}, val loss {entry['val_loss']:.4f}"
                  for path, entry in last["val_by_file"].items()]
    lines.append(f"checkpoints in {out} (best: {out / BEST}); TensorBoard: tensorboard --logdir {out / 'tb'}")
    return "\n".join(lines)
