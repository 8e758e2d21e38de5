"""A training run's directory: ``last.pt`` and ``best.pt`` written as a pair, the checkpoint
payload, the checks that a ``--resume`` continues the run's own settings and data, and the line
that says what an interrupted run kept."""

from __future__ import annotations

import os
import shutil
import signal
from pathlib import Path
from typing import Any

import numpy as np
import torch

from depthnav.config import TrainConfig, dump_yaml, embodiment_differences, to_dict
from depthnav.config.noise import PRESETS, NoiseConfig, resolve_noise
from depthnav.errors import DepthnavError
from depthnav.learn.checkpoint import checkpoint_config, checkpoint_embodiment, load_checkpoint, save_checkpoint
from depthnav.learn.data import DatasetMeta
from depthnav.learn.model import DepthNavNet
from depthnav.provenance import provenance
from depthnav.settings_files import FileRecord, changed_line, file_records, refuse_changed

LAST, BEST = "last.pt", "best.pt"
"""The checkpoints in a run directory: the latest epoch's, and the best validation loss's."""

RESUME_FREE = frozenset({"epochs", "lr", "device", "num_workers", "memory_budget_mb", "log_images",
                         "eval_batch_size", "few_steps_warning"})
"""Settings a resumed run may change: they only change speed, logging or how long it runs."""


def resume_checkpoint(out: Path, resume: bool) -> dict[str, Any] | None:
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


def check_resume(cfg: TrainConfig, ckpt: dict[str, Any]) -> TrainConfig:
    """The checkpoint's config, with only the epoch count and learning rate taken from ``cfg``
    (so a run can be extended, or continued at a lower rate after a NaN loss)."""
    saved = checkpoint_config(ckpt)
    for key in ("head", "arch", "labels"):
        if getattr(saved, key) != getattr(cfg, key):
            raise DepthnavError(f"the run was trained with --{key} {getattr(saved, key)}, not "
                                f"{getattr(cfg, key)}; resume with the same --{key} or start a new --out")
    mine, theirs = to_dict(cfg), to_dict(saved)
    differ = [f"{k} {theirs[k]!r} in the run vs {mine[k]!r}" for k in mine
              if k not in RESUME_FREE and mine[k] != theirs[k]]
    if differ:
        raise DepthnavError(f"--resume continues the run's own settings ({'; '.join(differ[:3])}); drop those "
                            "changes, or start a new --out (only --epochs and --lr may change)")
    done = int(ckpt["epoch"]) + 1
    if cfg.epochs <= done:
        raise DepthnavError(f"the run already has {done} epochs; nothing to resume with --epochs {cfg.epochs} "
                            f"(pass --epochs greater than {done} to extend it)")
    check_resume_augment(cfg, ckpt)
    for key in RESUME_FREE:
        setattr(saved, key, getattr(cfg, key))
    return saved


def augment_files(augment: str) -> dict[str, FileRecord]:
    """The settings file a run's ``--augment`` names, with its sha256 (none for a preset)."""
    return file_records({"augment": augment}, PRESETS)


def check_resume_augment(cfg: TrainConfig, ckpt: dict[str, Any]) -> None:
    """A resumed run must draw the noise it was trained with: refuse, naming the file, when the
    ``--augment`` file (the same path, as :func:`check_resume` made sure) holds other bytes than
    the checkpoint's run read (``settings_files``), or resolves to other noise parameters than
    it recorded (``augment.noise``, which checkpoints from before the hash was kept hold too)."""
    now = augment_files(cfg.augment)
    if not now:
        return
    since, fix = "the run's checkpoints were written", "restore it, or start a new --out"
    refuse_changed(ckpt.get("settings_files"), now, since, fix)
    saved = ckpt.get("augment")
    if isinstance(saved, dict) and saved.get("setting") == cfg.augment and "noise" in saved \
            and saved["noise"] != to_dict(resolve_noise(cfg.augment, "augment")):
        raise DepthnavError(changed_line("augment", cfg.augment, since, fix))


def trained_files(ckpt: dict[str, Any]) -> list[dict[str, Any]]:
    """The training files a checkpoint records (path, schema_version, seed, split, n_samples,
    weight), in --data order; a checkpoint from before several files were possible names one,
    of weight 1."""
    if "datasets" in ckpt:
        return list(ckpt["datasets"])
    return [{**ckpt["dataset"], "weight": 1.0}]


def check_resume_data(ckpt: dict[str, Any], metas: list[DatasetMeta], weights: list[float]) -> None:
    """A resumed run must read the data it was trained on: the same embodiment and the same
    files, in the same order, with the same weights."""
    saved = trained_files(ckpt)
    if len(saved) != len(metas):
        raise DepthnavError(f"the run was trained on {len(saved)} --data files ({', '.join(s['path'] for s in saved)}), "
                            f"not {len(metas)}; resume with the same --data list or start a new --out")
    differ = embodiment_differences(checkpoint_embodiment(ckpt), metas[0].embodiment)
    for i, (was, meta, weight) in enumerate(zip(saved, metas, weights)):
        differ += [f"{key} {was[key]!r} vs {value!r}" for key, value in
                   (("seed", meta.seed), ("split", meta.split), ("n_samples", meta.n_samples)) if was[key] != value]
        if differ:
            raise DepthnavError(f"--data {meta.path} is not the file this run was trained on ({'; '.join(differ[:4])}); "
                                f"resume with {was['path']} or start a new --out")
        _check_fingerprint("--data", was, meta, "trained")
        if float(was["weight"]) != weight:
            raise DepthnavError(f"the run weighted --data {was['path']} by {float(was['weight']):g}, not {weight:g}; "
                                "resume with the same --data-weights or start a new --out")


def check_resume_val(ckpt: dict[str, Any], metas: list[DatasetMeta]) -> None:
    """A resumed run must validate on the files it validated on (``best.pt`` compares their
    losses across epochs); a checkpoint from before several --val files were kept passes."""
    saved = ckpt.get("val_datasets")
    if saved is None:
        return
    now = [(m.seed, m.split, m.n_samples) for m in metas]
    if [(s["seed"], s["split"], s["n_samples"]) for s in saved] != now:
        raise DepthnavError(f"the run validated on {', '.join(s['path'] for s in saved)}; resume with the same "
                            "--val list (best.pt compares their losses) or start a new --out")
    for was, meta in zip(saved, metas):
        _check_fingerprint("--val", was, meta, "validated")


def _check_fingerprint(option: str, was: dict[str, Any], meta: DatasetMeta, done: str) -> None:
    """Refuse, naming the file, a ``--data`` or ``--val`` file whose contents (its fingerprint:
    :func:`depthnav.learn.data.fingerprint`) are not those of the file the run ``done`` (trained,
    validated) on; a record from before fingerprints were kept is not compared."""
    if not was.get("fingerprint") or was["fingerprint"] == meta.fingerprint:
        return
    if Path(was["path"]) == meta.path:
        raise DepthnavError(f"{option} {meta.path} changed since the run {done} on it (other scenes, noise, stats "
                            "or labels for the same seed, split and samples); restore it, or start a new --out")
    raise DepthnavError(f"{option} {meta.path} is not the file this run {done} on ({was['path']}: the same seed, "
                        f"split and samples, other contents); resume with {was['path']} or start a new --out")


def dataset_records(records: list[dict[str, Any]], metas: list[DatasetMeta]) -> list[dict[str, Any]]:
    """``records`` (one per file of ``metas``, in order) each with its file's ``fingerprint``."""
    return [{**record, "fingerprint": meta.fingerprint} for record, meta in zip(records, metas)]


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


def kept(run_dir: Path, out: Path, epochs: int) -> str:
    """What an interrupted run of ``epochs`` epochs leaves, and how to go on (only options that
    exist: a run whose last epoch was saved before the signal has nothing left to resume)."""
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
    if epoch + 1 >= epochs:
        return (f"all {epochs} epochs had finished: {out / BEST} and {last} are complete (only the closing "
                f"summary was not printed; `depthnav evaluate --checkpoint {out / BEST}` reports it)")
    return f"{last} holds epoch {epoch}; rerun with --resume to continue"


def payload(model: DepthNavNet, optimizer: torch.optim.Optimizer, cfg: TrainConfig, epoch: int,
            best_loss: float, meta: DatasetMeta, prior: dict[str, Any], record: dict[str, Any],
            files: list[dict[str, Any]], noise: NoiseConfig, forced: list[str] | None = None,
            settings: dict[str, FileRecord] | None = None) -> dict[str, Any]:
    """The checkpoint of epoch ``epoch``: the model and optimiser state, the CPU RNG state, the
    resolved config, the training data's generation config and (merged) stats, its prior, the
    training files (``files``: :func:`depthnav.learn.mixture.file_records`; ``dataset`` is the
    first, as a one-file run always recorded it), the augmentation (``augment``) and the settings
    files the run read (``settings``: :func:`augment_files`, with their sha256), the epoch's record
    and provenance (plain values and tensors, so it loads with weights_only=True)."""
    first = {key: value for key, value in files[0].items() if key != "weight"}
    return {
        "model": model.state_dict(), "optimizer": optimizer.state_dict(), "epoch": epoch,
        "rng": torch.get_rng_state(), "best_val_loss": best_loss, "config": dump_yaml(cfg),
        "generation": dump_yaml(meta.embodiment),
        "head": cfg.head, "arch": cfg.arch, "labels": cfg.labels,
        "threshold": meta.threshold, "tie_tolerance": cfg.tie_tolerance,
        "angles": torch.from_numpy(np.asarray(meta.angles, dtype=np.float64)),
        "image_size": list(meta.image_size), "camera": meta.camera,
        "stats": {"mean": torch.from_numpy(meta.mean), "std": torch.from_numpy(meta.std),
                  "valid_fraction": torch.from_numpy(meta.valid_fraction)},
        "dataset": first, "datasets": files,
        "prior": prior, "metrics": _plain(record),
        "augment": {"setting": cfg.augment, "noise": to_dict(noise)}, "settings_files": dict(settings or {}),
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
