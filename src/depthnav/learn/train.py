"""`depthnav train`: fine-tune a network on a generated dataset, evaluating after every epoch.

Runs are deterministic on the CPU: the initialisation, each epoch's shuffle (seeded by the run
seed and the epoch) and dropout (the CPU RNG state is checkpointed) are reproduced exactly, so a
resumed run ends with the same weights as an uninterrupted one.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, TensorDataset
from tqdm import tqdm

from depthnav.config import TrainConfig, dump_yaml, load_config, to_dict
from depthnav.errors import DepthnavError, Interrupted, interrupts_held, signal_name
from depthnav.config import world_differences
from depthnav.config.noise import NoiseConfig, resolve_noise
from depthnav.learn.checkpoint import build_model, checkpoint_config, checkpoint_world, load_checkpoint, save_checkpoint
from depthnav.learn.data import (MIB, DatasetMeta, DepthDataset, check_compatible, images_nbytes, make_loader,
                                read_meta, targets_for)
from depthnav.learn.distributed import (RankBatches, Ranks, gather_rows, global_mean, launched, loss_weight, start,
                                        stop, wrap)
from depthnav.learn.head_metrics import head_metrics, training_prior
from depthnav.learn.model import DepthNavNet, loss_fn, scores
from depthnav.learn.weights import load_alexnet_weights
from depthnav.noise import SensorNoise
from depthnav.rng import epoch_seed
from depthnav.paths import OutputLock, aside, prepare_output, replace_directory
from depthnav.provenance import provenance

LAST, BEST = "last.pt", "best.pt"


@dataclass
class TrainResult:
    out: Path
    epochs_run: int
    best_val_loss: float
    history: list[dict[str, Any]] = field(default_factory=list)
    """One record per epoch run: losses, throughput and the validation metrics."""


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far, MiB (Linux reports ru_maxrss in KiB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def pick_device(choice: str) -> torch.device:
    if choice not in ("auto", "cpu", "cuda"):
        raise DepthnavError(f"--device must be auto, cpu or cuda; got {choice!r}")
    if choice == "cuda" and not torch.cuda.is_available():
        raise DepthnavError("--device cuda was asked for but no CUDA device is available; use --device auto")
    if choice == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(choice)


def _resume_checkpoint(out: Path, resume: bool) -> dict[str, Any] | None:
    """The checkpoint to resume from, or None for a fresh run; a stale or missing ``best.pt`` is
    restored from it and leftover ``.tmp`` files are removed."""
    if not resume:
        return None
    if not (out / LAST).is_file():
        raise DepthnavError(f"nothing to resume: {out / LAST} does not exist; run without --resume")
    ckpt = load_checkpoint(out / LAST)
    for stale in out.glob("*.tmp"):
        stale.unlink(missing_ok=True)
    restore_best(out, ckpt)
    return ckpt


def _check_resume(cfg: TrainConfig, ckpt: dict[str, Any]) -> TrainConfig:
    """The checkpoint's config, with only the epoch count and learning rate taken from ``cfg``
    (so a run can be extended, or continued at a lower rate after a NaN loss)."""
    saved = checkpoint_config(ckpt)
    for key in ("head", "arch", "labels"):
        if getattr(saved, key) != getattr(cfg, key):
            raise DepthnavError(f"the run was trained with --{key} {getattr(saved, key)}, not "
                                f"{getattr(cfg, key)}; resume with the same --{key} or start a new --out")
    mine, theirs = to_dict(cfg), to_dict(saved)
    # Settings that only change speed or logging may differ on resume; anything that changes
    # what is learned may not.
    free = {"epochs", "lr", "device", "num_workers", "memory_budget_mb", "log_images", "eval_batch_size"}
    differ = [f"{k} {theirs[k]!r} in the run vs {mine[k]!r}" for k in mine if k not in free and mine[k] != theirs[k]]
    if differ:
        raise DepthnavError(f"--resume continues the run's own settings ({'; '.join(differ[:3])}); drop those "
                            "changes, or start a new --out (only --epochs and --lr may change)")
    done = int(ckpt["epoch"]) + 1
    if cfg.epochs <= done:
        raise DepthnavError(f"the run already has {done} epochs; nothing to resume with --epochs {cfg.epochs} "
                            f"(pass --epochs greater than {done} to extend it)")
    for key in free:
        setattr(saved, key, getattr(cfg, key))
    return saved


def _check_resume_data(ckpt: dict[str, Any], meta: DatasetMeta) -> None:
    """A resumed run must read the data it was trained on: the same world and the same file."""
    saved = ckpt["dataset"]
    differ = world_differences(checkpoint_world(ckpt), meta.world)
    differ += [f"{key} {saved[key]!r} vs {value!r}" for key, value in
               (("seed", meta.seed), ("split", meta.split), ("n_samples", meta.n_samples)) if saved[key] != value]
    if differ:
        raise DepthnavError(f"--data {meta.path} is not the file this run was trained on ({'; '.join(differ[:4])}); "
                            f"resume with {saved['path']} or start a new --out")


def cached_features(model: DepthNavNet, dataset: DepthDataset, batch_size: int,
                    device: torch.device, progress: bool, desc: str) -> torch.Tensor:
    """Backbone features of every image (eval mode, no dropout): (N, F) float32 on the CPU."""
    loader = make_loader(dataset, batch_size, shuffle=False)
    out = []
    model.eval()
    with torch.no_grad():
        for depth, _ in tqdm(loader, desc=desc, unit="batch", disable=not progress, leave=False):
            out.append(model.features(depth.to(device)).float().cpu())
    return torch.cat(out)


def _forward(model: DepthNavNet, frozen: bool) -> nn.Module:
    """What a batch goes through: the model, or (frozen) its neck and head on cached features."""
    return _FromFeatures(model) if frozen else model


def predict(model: DepthNavNet, loader: DataLoader, frozen: bool, device: torch.device,
            amp: bool) -> tuple[np.ndarray, float]:
    """Activated outputs for every sample of ``loader`` and the mean loss."""
    model.eval()
    forward = _forward(model, frozen)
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


def train(cfg: TrainConfig, data: Path, val: Path, out: Path, resume: bool = False,
          overwrite: bool = False, progress: bool = True, force: bool = False) -> TrainResult:
    """Train ``cfg`` on ``data``, evaluate on ``val`` every epoch, checkpoint into ``out``.

    ``out`` is locked for the run (a second run on it is refused). An ``overwrite`` trains into
    ``OUT.new`` and replaces ``out`` only when the run is complete. ``force`` accepts a ``val``
    generated for another world (warned, and recorded in the checkpoints' provenance). Under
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
                raise Interrupted(_kept(aside(out) if replacing else out, out), signal_name(exc)) from None
        except Exception as exc:
            killed = _loader_killed_by(exc) if isinstance(exc, RuntimeError) else None
            if killed is not None:
                with interrupts_held():  # a signal to the process group reached a loader worker first
                    raise Interrupted(_kept(aside(out) if replacing else out, out), killed) from None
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
    cfg.validate()
    if cfg.batch_size < ranks.world:
        raise DepthnavError(f"batch_size {cfg.batch_size} is the global batch and must be at least the "
                            f"{ranks.world} training processes; raise --batch-size")
    train_meta, val_meta = read_meta(data, cfg.labels), read_meta(val, cfg.labels)
    forced = check_compatible(train_meta, val_meta, force)
    for line in forced if ranks.main else []:
        print(f"warning: {line}; trained anyway (--force, recorded in the checkpoints)", file=sys.stderr)
    ckpt = _resume_checkpoint(out, resume)
    if ckpt is not None:
        cfg = _check_resume(cfg, ckpt)
        _check_resume_data(ckpt, train_meta)
    device = pick_device(cfg.device)
    start(ranks, device)
    amp = device.type == "cuda"
    state = None
    if cfg.arch == "alexnet" and ckpt is None:
        state = load_alexnet_weights(cfg.weights)
    run_dir = out
    if ckpt is None and ranks.main:  # inputs checked first
        run_dir = prepare_output(out, overwrite=overwrite, directory=True, resumable=True, inputs=(data, val))
    if cfg.batch_size > train_meta.n_samples and ranks.main:
        print(f"warning: batch_size {cfg.batch_size} exceeds the {train_meta.n_samples} samples of {data}: each "
              "epoch is a single batch", file=sys.stderr)
    torch.manual_seed(cfg.seed)
    model = build_model(cfg, train_meta.mean, train_meta.std, train_meta.valid_fraction,
                        len(train_meta.angles), state).to(device)
    frozen = cfg.freeze_backbone
    trainable = [*model.neck.parameters(), *model.head.parameters()] if frozen else list(model.parameters())
    if frozen:
        for p in model.backbone.parameters():
            p.requires_grad_(False)
    optimizer = torch.optim.Adam(trainable, lr=cfg.lr, weight_decay=cfg.weight_decay)
    start_epoch, best_loss = 0, math.inf
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        for group in optimizer.param_groups:
            group["lr"] = cfg.lr
        start_epoch, best_loss = int(ckpt["epoch"]) + 1, float(ckpt["best_val_loss"])

    train_targets = targets_for(train_meta, cfg.head, cfg.tie_tolerance)
    val_targets = targets_for(val_meta, cfg.head, cfg.tie_tolerance)
    dataset_bytes = images_nbytes(train_meta) + images_nbytes(val_meta)
    in_memory = dataset_bytes <= cfg.memory_budget_mb * MIB
    noise = resolve_noise(cfg.augment, "augment")
    augment = SensorNoise(noise, train_meta.world.camera, "train/augment", cfg.seed) if noise.active else None
    train_set: torch.utils.data.Dataset = DepthDataset(train_meta.path, train_targets, in_memory, augment)
    val_set: torch.utils.data.Dataset = DepthDataset(val_meta.path, val_targets, in_memory)
    feature_seconds = 0.0
    if frozen:  # each rank caches its share of the images; every rank gets all the features
        t0 = time.perf_counter()
        train_set = TensorDataset(_shared_features(model, train_set, cfg, device, progress, ranks, "train"),
                                  train_set.targets)
        val_set = TensorDataset(_shared_features(model, val_set, cfg, device, progress, ranks, "val"),
                                val_set.targets)
        feature_seconds = time.perf_counter() - t0
    if ckpt is not None:
        torch.set_rng_state(ckpt["rng"])  # after feature caching, which draws no random numbers
    val_loader = make_loader(val_set, cfg.eval_batch_size, shuffle=False, num_workers=cfg.num_workers)
    prior = training_prior(cfg.head, train_meta.distance, train_meta.angles, train_meta.threshold,
                           cfg.tie_tolerance)

    from depthnav.learn.tensorboard_log import RunLogger

    steps_per_epoch = len(RankBatches(len(train_set), cfg.batch_size, 0, ranks))  # one rank: ceil(n / batch)
    logger: Any = RunLogger(run_dir / "tb", cfg, steps_per_epoch, start_epoch) if ranks.main else _Silent()
    trainer = wrap(_forward(model, frozen), ranks, device)
    result = TrainResult(out, 0, best_loss)
    best_epoch = int(ckpt.get("best_epoch", -1)) if ckpt is not None else -1
    try:
        for epoch in range(start_epoch, cfg.epochs):
            generator = torch.Generator().manual_seed(epoch_seed(cfg.seed, epoch))
            if isinstance(train_set, DepthDataset):
                train_set.epoch = epoch  # each epoch draws each image's noise afresh
            workers = 0 if frozen else cfg.num_workers
            if ranks.distributed:  # this rank's share of the one-process run's batches
                loader = make_loader(train_set, cfg.batch_size, False, generator, workers,
                                     batch_sampler=RankBatches(len(train_set), cfg.batch_size,
                                                               epoch_seed(cfg.seed, epoch), ranks))
            else:
                loader = make_loader(train_set, cfg.batch_size, shuffle=True, generator=generator, num_workers=workers)
            t0 = time.perf_counter()
            train_loss = _train_one_epoch(model, loader, optimizer, frozen, device, amp, epoch,
                                          steps_per_epoch, logger, progress, run_dir, trainer, ranks)
            epoch_seconds = time.perf_counter() - t0
            if not ranks.main:
                continue  # rank 0 validates and writes; the others go on to the next epoch
            outputs, val_loss = predict(model, val_loader, frozen, device, amp)
            metrics = head_metrics(cfg.head, outputs, val_meta.distance, val_meta.angles,
                                   val_meta.threshold, cfg.tie_tolerance)
            record = {"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss,
                      "samples_per_s": len(train_set) / epoch_seconds, "epoch_seconds": epoch_seconds,
                      "feature_cache_seconds": feature_seconds, "lr": optimizer.param_groups[0]["lr"],
                      "in_memory": in_memory, "dataset_mib": dataset_bytes / MIB, "peak_rss_mib": peak_rss_mib(),
                      "metrics": metrics}
            logger.epoch(record, outputs, val_meta, val_targets)
            result.history.append(record)
            if val_loss < best_loss:
                best_loss, best_epoch = val_loss, epoch
            payload = _payload(model, optimizer, cfg, epoch, best_loss, train_meta, prior, record, data, noise, forced)
            payload["best_epoch"] = best_epoch
            payload["val_dataset"] = {"path": str(val), "seed": val_meta.seed, "split": val_meta.split,
                                      "n_samples": val_meta.n_samples}
            write_pair(run_dir, payload)
            result.epochs_run += 1
            result.best_val_loss = best_loss
    finally:
        logger.close(result)
        if ranks.main:
            for stale in run_dir.glob("*.tmp"):
                stale.unlink(missing_ok=True)
    if ranks.main:
        replace_directory(run_dir, out)
    return result


class _Silent:
    """The TensorBoard logger of a rank other than 0: nothing is written."""

    def step(self, *args: Any) -> None:
        pass

    epoch = close = step


class _FromFeatures(nn.Module):
    """The neck and head on cached backbone features, as a module (for DistributedDataParallel)."""

    def __init__(self, model: DepthNavNet) -> None:
        super().__init__()
        self.model = model

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.model.from_features(features)


def _shared_features(model: DepthNavNet, dataset: DepthDataset, cfg: TrainConfig, device: torch.device,
                     progress: bool, ranks: Ranks, name: str) -> torch.Tensor:
    """Every image's backbone features, each rank computing every world-th image's."""
    mine = torch.utils.data.Subset(dataset, range(ranks.rank, len(dataset), ranks.world))
    features = cached_features(model, mine, cfg.eval_batch_size, device, progress, f"caching {name} features")
    return gather_rows(features, ranks, len(dataset))


def write_pair(run_dir: Path, payload: dict[str, Any]) -> None:
    """Write ``last.pt``, then, when this epoch is the best so far, ``best.pt`` as a copy of it.

    Each file is replaced atomically, so at every instant ``best.pt`` is the best epoch up to
    ``last.pt``'s, or one epoch behind when the run stopped between the two writes; ``last.pt``
    records ``best_epoch``, which is how a resumed run notices and restores it."""
    save_checkpoint(run_dir / LAST, payload)
    if payload["best_epoch"] == payload["epoch"]:
        _copy_atomically(run_dir / LAST, run_dir / BEST)


def restore_best(run_dir: Path, last: dict[str, Any]) -> bool:
    """Rewrite a ``best.pt`` that is missing or stale when ``last.pt`` is the best epoch;
    True when it did."""
    best = run_dir / BEST
    if last.get("best_epoch") != last["epoch"]:
        return False
    if best.is_file():
        try:
            if int(load_checkpoint(best)["epoch"]) == int(last["epoch"]):
                return False
        except DepthnavError:
            pass  # a damaged best.pt is rewritten
    _copy_atomically(run_dir / LAST, best)
    return True


def _copy_atomically(src: Path, dst: Path) -> None:
    tmp = dst.with_name(dst.name + ".tmp")
    shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


def _kept(run_dir: Path, out: Path) -> str:
    """What an interrupted run leaves, and how to go on (only options that exist)."""
    # The DataLoader's SIGCHLD handler raises when a worker dies (as the workers do when the
    # whole group is signalled); it must not fire while the checkpoint is read back here.
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    last = run_dir / LAST
    epoch = None
    if last.is_file():
        try:
            epoch = int(load_checkpoint(last)["epoch"])
        except DepthnavError:
            epoch = None
    if run_dir != out:
        kept = f"epoch {epoch} of the new run is in {run_dir}" if epoch is not None else "the new run had no checkpoint yet"
        return f"{kept}; {out} is unchanged; rerun with --overwrite to start the new run again"
    if epoch is None:
        return f"no checkpoint yet in {out}; rerun with --overwrite to start again"
    return f"{last} holds epoch {epoch}; rerun with --resume to continue"


def _train_one_epoch(model: DepthNavNet, loader: DataLoader, optimizer: torch.optim.Optimizer,
                     frozen: bool, device: torch.device, amp: bool, epoch: int, steps_per_epoch: int,
                     logger: Any, progress: bool, out: Path, forward: Callable[[torch.Tensor], torch.Tensor],
                     ranks: Ranks = Ranks()) -> float:
    """One epoch through ``forward`` (the model, or its DistributedDataParallel wrapper); the mean
    training loss over every rank's samples."""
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
            optimizer.step()
            total += value * len(y)
            count += len(y)
            rate = count / max(time.perf_counter() - started, 1e-9)
            bar.set_postfix(loss=f"{total / count:.4f}", samples_s=f"{rate:.0f}")
            logger.step(epoch * steps_per_epoch + step, value)
    return global_mean(total, count, ranks)


def _payload(model: DepthNavNet, optimizer: torch.optim.Optimizer, cfg: TrainConfig, epoch: int,
             best_loss: float, meta: DatasetMeta, prior: dict[str, Any], record: dict[str, Any],
             data: Path, noise: NoiseConfig, forced: list[str] | None = None) -> dict[str, Any]:
    return {
        "model": model.state_dict(), "optimizer": optimizer.state_dict(), "epoch": epoch,
        "rng": torch.get_rng_state(), "best_val_loss": best_loss, "config": dump_yaml(cfg),
        "generation": dump_yaml(meta.world),
        "head": cfg.head, "arch": cfg.arch, "labels": cfg.labels,
        "threshold": meta.threshold, "tie_tolerance": cfg.tie_tolerance,
        "angles": torch.from_numpy(np.asarray(meta.angles, dtype=np.float64)),
        "image_size": list(meta.image_size), "camera": meta.camera,
        "stats": {"mean": torch.from_numpy(meta.mean), "std": torch.from_numpy(meta.std),
                  "valid_fraction": torch.from_numpy(meta.valid_fraction)},
        "dataset": {"path": str(data), "schema_version": meta.schema_version, "seed": meta.seed,
                    "split": meta.split, "n_samples": meta.n_samples},
        "prior": prior, "metrics": _plain(record),
        "augment": {"setting": cfg.augment, "noise": to_dict(noise)},
        "provenance": provenance(seed=cfg.seed, torch=str(torch.__version__), forced_mismatches=forced or []),
    }


def _plain(value: Any) -> Any:
    """Metrics as plain Python values (checkpoints load with weights_only=True)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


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
