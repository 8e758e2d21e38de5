"""What `depthnav train` checks before it writes anything: the config, the training files (one
or several, mixable), the held-out files (comparable with the training data and held out from
every training file), the mixture weights and, on ``--resume``, that the run goes on with its own
settings and data."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from depthnav.config import TrainConfig
from depthnav.errors import DepthnavError
from depthnav.learn.data import DatasetMeta, check_compatible, check_held_out, check_training_files, read_meta
from depthnav.learn.distributed import Ranks
from depthnav.learn.mixture import Mixture, check_epoch, check_weights, training_meta
from depthnav.learn.run_directory import check_resume, check_resume_data, check_resume_val, resume_checkpoint


@dataclass
class TrainInputs:
    """A run's checked inputs."""

    cfg: TrainConfig
    """The config to train: the resumed run's own, or the one given."""
    train_metas: list[DatasetMeta]
    """Each --data file's metadata, in order."""
    train_meta: DatasetMeta
    """All of them as one (merged stats, every sample's distances): what the model is built from."""
    val_metas: list[DatasetMeta]
    """Each --val file's metadata; the first chooses best.pt."""
    mixture: Mixture
    forced: list[str]
    """Embodiment mismatches of --val files accepted with --force."""
    ckpt: dict[str, Any] | None
    """The checkpoint resumed from (None for a fresh run)."""


def as_paths(value: Path | str | Sequence[Path | str], option: str) -> list[Path]:
    """One path or several as a list, refusing none at all."""
    paths = [Path(value)] if isinstance(value, (str, Path)) else [Path(v) for v in value]
    if not paths:
        raise DepthnavError(f"give at least one {option} file")
    resolved = [p.resolve() for p in paths]
    for i, path in enumerate(paths):
        if resolved[i] in resolved[:i]:
            twice = " (a --data-weights weight of 2 counts a file twice)" if option == "--data" else ""
            raise DepthnavError(f"{option} {path} is given twice; give each file once{twice}")
    return paths


def check_distinct_scenes(metas: list[DatasetMeta]) -> None:
    """Refuse two --data files of the same scenes (seed and split, the rule that keeps a --val
    held out): a copy of a file, or a file and its prefix, under another path."""
    for i, meta in enumerate(metas):
        for other in metas[:i]:
            if (meta.seed, meta.split) == (other.seed, other.split):
                raise DepthnavError(f"--data {meta.path} has the same scenes as --data {other.path} (seed {meta.seed}, "
                                    f"split {meta.split}); give it once (a --data-weights weight of 2 counts a file "
                                    "twice) or generate one of them with another --seed")


def check_inputs(cfg: TrainConfig, data: list[Path], val: list[Path], out: Path, resume: bool, force: bool,
                 ranks: Ranks, weights: list[float] | None) -> TrainInputs:
    """Read and check every input (warning on rank 0 about mismatches accepted with ``force``),
    or raise a one-line DepthnavError."""
    cfg.validate()
    if cfg.batch_size < ranks.world:
        raise DepthnavError(f"batch_size {cfg.batch_size} is the global batch and must be at least the "
                            f"{ranks.world} training processes; raise --batch-size")
    checked = check_weights(weights, len(data))
    train_metas = [read_meta(path, cfg.labels) for path in data]
    check_training_files(train_metas)
    check_distinct_scenes(train_metas)
    val_metas = [read_meta(path, cfg.labels) for path in val]
    forced: list[str] = []
    for meta in val_metas:
        forced += check_compatible(train_metas[0], meta, force)
        for other in train_metas[1:]:
            check_held_out(other, meta)
    for line in forced if ranks.main else []:
        print(f"warning: {line}; trained anyway (--force, recorded in the checkpoints)", file=sys.stderr)
    mixture = Mixture(tuple(m.n_samples for m in train_metas), tuple(checked))
    check_epoch(mixture)
    ckpt = resume_checkpoint(out, resume)
    if ckpt is not None:
        cfg = check_resume(cfg, ckpt)
        check_resume_data(ckpt, train_metas, checked)
        check_resume_val(ckpt, val_metas)
    return TrainInputs(cfg, train_metas, training_meta(train_metas), val_metas, mixture, forced, ckpt)


def few_steps_warning(cfg: TrainConfig, mixture: Mixture, ranks: Ranks) -> str | None:
    """The warning for a run too short to learn (fewer than ``cfg.few_steps_warning`` optimiser
    steps in all), naming its steps and the fix; None when it has enough."""
    per_epoch = mixture.steps(cfg.batch_size, ranks)
    total = cfg.epochs * per_epoch
    if total >= cfg.few_steps_warning:
        return None
    return (f"warning: this run takes {total} optimiser steps in all ({cfg.epochs} epochs x {per_epoch} batches of "
            f"{cfg.batch_size} from {mixture.epoch_samples} samples), fewer than the {cfg.few_steps_warning} it needs "
            "to learn more than the prior; lower --batch-size or raise --epochs (--set few_steps_warning=0 "
            "silences this)")
