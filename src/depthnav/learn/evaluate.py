"""`depthnav evaluate`: metrics of one or more checkpoints on a dataset beside the trivial
baseline (the training set's per-angle prior), as a table and JSON."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from depthnav.config import GenerateConfig, embodiment_differences, to_dict
from depthnav.config.noise import NoiseConfig, noise_labels, resolve_noise
from depthnav.config.noise import noise_seed as checked_noise_seed
from depthnav.errors import DepthnavError
from depthnav.learn.checkpoint import checkpoint_config, checkpoint_embodiment, load_checkpoint, model_from_checkpoint
from depthnav.learn.data import DatasetMeta, DepthDataset, make_loader, read_meta
from depthnav.learn.head_metrics import baseline_outputs, head_metrics
from depthnav.learn.model import scores
from depthnav.learn.run_directory import trained_files
from depthnav.learn.timing import median_seconds
from depthnav.noise import SensorNoise
from depthnav.paths import require_new_file
from depthnav.trajectory import departure_angles

TABLE_ROWS = ("accuracy", "precision", "recall", "f1", "roc_auc", "top1_precision", "top3_precision",
              "top5_precision", "top7_precision", "top5_of_achievable", "images_with_free", "top1_any_free",
              "top3_any_free", "top5_any_free", "top7_any_free", "top1_accuracy", "top5_accuracy", "angle_mae", "mae",
              "best_top1_accuracy", "best_top5_accuracy", "best_angle_mae", "latency_ms_batch1")


def column_labels(checkpoints: list[Path]) -> list[str]:
    """Each checkpoint's column label: the last two parts of its path (``run/best.pt``), or as
    many more as it takes to tell the checkpoints apart (``iter1/run/best.pt``, ``iter2/...``)."""
    parts = [Path(p).resolve().parts for p in checkpoints]
    depth = 2
    while depth < max(len(p) for p in parts) and len({p[-depth:] for p in parts}) < len(parts):
        depth += 1
    return ["/".join(p[-depth:]) for p in parts]


@dataclass
class EvalReport:
    data: str
    columns: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Column name -> metrics (the baseline first, then each checkpoint)."""
    info: dict[str, dict[str, Any]] = field(default_factory=dict)
    forced: list[str] = field(default_factory=list)
    """Embodiment mismatches accepted with --force."""
    noise: dict[str, Any] = field(default_factory=dict)
    """Noise setting -> its resolved parameters, for the settings evaluated (``none``: clean)."""


def evaluate(checkpoints: list[Path], data: Path, batch_size: int = 256, force: bool = False,
             noises: list[str] | None = None, noise_seed: int = 0) -> EvalReport:
    """Evaluate each checkpoint on ``data`` (CPU); the baseline comes from the first one's prior.

    The robot, camera, trajectory family and labels come from each checkpoint; data generated for
    another embodiment is refused unless ``force`` (then a warning is printed and recorded). Each
    setting of ``noises`` (default: clean only) evaluates on noisy copies of the images, image i
    keyed by (``noise_seed``, i), so every checkpoint sees the same noisy images; the labels stay
    the clean scene's."""
    settings = _check_request(checkpoints, noises or ["none"])
    report = EvalReport(str(data))
    labels, noise_names = column_labels(checkpoints), noise_labels(list(settings))
    for i, path in enumerate(checkpoints):
        ckpt = load_checkpoint(path)
        cfg = checkpoint_config(ckpt)
        meta = read_meta(data, cfg.labels)
        embodiment = checkpoint_embodiment(ckpt)
        report.forced += _check_embodiment(path, data, ckpt, meta, embodiment, force)
        angles = departure_angles(embodiment.trajectory)
        threshold, tie = embodiment.labels.collision_free_threshold, float(ckpt["tie_tolerance"])
        if i == 0:
            base = baseline_outputs(cfg.head, ckpt["prior"], meta.n_samples)
            report.columns["baseline (train prior)"] = head_metrics(cfg.head, base, meta.distance,
                                                                    angles, threshold, tie)
        model = model_from_checkpoint(ckpt)
        for spec, noise in settings.items():
            sensor = SensorNoise(noise, meta.embodiment.camera, "evaluate/noise", noise_seed) if noise.active else None
            metrics = _metrics(model, cfg.head, data, meta, sensor, batch_size, angles, threshold, tie)
            name = f"{labels[i]} ({cfg.arch}, {cfg.head})"
            if list(settings) != ["none"]:
                name += f" [{noise_names[spec]}]"
            report.columns[name] = metrics
            report.info[name] = {"epoch": int(ckpt["epoch"]), "labels": cfg.labels, "head": cfg.head,
                                 "arch": cfg.arch, "threshold": threshold, "samples": meta.n_samples,
                                 "noise": spec, "noise_seed": noise_seed,
                                 "trained_with": ckpt.get("augment", {}).get("setting", "none")}
            report.noise[spec] = to_dict(noise)
    return report


def _check_request(checkpoints: list[Path], noises: list[str]) -> dict[str, NoiseConfig]:
    """The resolved noise settings, after refusing no checkpoint and repeated ones."""
    if not checkpoints:
        raise DepthnavError("give at least one --checkpoint")
    settings = {spec: resolve_noise(spec, "--noise") for spec in noises}
    if len(settings) != len(noises):
        raise DepthnavError("a --noise setting is given twice; give each once")
    seen = [str(Path(c).resolve()) for c in checkpoints]
    if len(set(seen)) != len(seen):
        raise DepthnavError("a --checkpoint is given twice; give each checkpoint once")
    return settings


def _check_embodiment(path: Path, data: Path, ckpt: dict[str, Any], meta: DatasetMeta,
                      embodiment: GenerateConfig, force: bool) -> list[str]:
    """The warnings to record for evaluating the checkpoint at ``path`` on ``data``: an embodiment
    mismatch accepted with ``force`` (refused without it, or when the shapes differ), and data
    that is the checkpoint's own training file; each is printed as a warning too."""
    forced = []
    differ = embodiment_differences(embodiment, meta.embodiment)
    if differ:
        message = (f"{data} was generated for another embodiment than {path} was trained for "
                   f"({'; '.join(differ[:4])})")
        shapes_differ = (list(meta.image_size) != [embodiment.camera.height, embodiment.camera.width]
                         or len(meta.angles) != embodiment.trajectory.n_angles)
        if not force or shapes_differ:
            raise DepthnavError(message + "; evaluate on data generated with the model's settings"
                                + ("" if shapes_differ else ", or pass --force"))
        print(f"warning: {message}; evaluated anyway (--force)", file=sys.stderr)
        forced.append(message)
    files = trained_files(ckpt)
    for trained_on in files:
        if (trained_on["seed"], trained_on["split"], trained_on["n_samples"]) != (meta.seed, meta.split, meta.n_samples):
            continue
        which = "the file" if len(files) == 1 else "one of the files"
        line = (f"{data} is {which} {path} was trained on (seed {meta.seed}, split {meta.split}); these "
                "metrics are not held-out")
        print(f"warning: {line}", file=sys.stderr)
        forced.append(line)
        break
    return forced


def _metrics(model: torch.nn.Module, head: str, data: Path, meta: DatasetMeta, sensor: SensorNoise | None,
             batch_size: int, angles: np.ndarray, threshold: float, tie: float) -> dict[str, Any]:
    """The head's metrics of ``model`` on every image of ``data`` (noisy through ``sensor`` when
    given), and its batch-1 latency in milliseconds."""
    loader = make_loader(DepthDataset(data, np.zeros(meta.n_samples), noise=sensor), batch_size, shuffle=False)
    outputs = []
    with torch.no_grad():
        for depth, _ in loader:
            outputs.append(scores(model(depth), head).numpy())
    metrics = head_metrics(head, np.concatenate(outputs), meta.distance, angles, threshold, tie)
    first = next(iter(loader))[0][:1]
    metrics["latency_ms_batch1"] = 1000.0 * median_seconds(model, first, 20)
    return metrics


def format_table(report: EvalReport) -> str:
    names = list(report.columns)
    width = max(24, *(len(n) for n in names))
    lines = [f"evaluation on {report.data}",
             f"{'metric':<20}" + "".join(f"{n:>{width + 2}}" for n in names)]
    for row in TABLE_ROWS:
        values = [report.columns[n].get(row) for n in names]
        if all(v is None for v in values):
            continue
        cells = "".join(f"{'-' if v is None or (isinstance(v, float) and math.isnan(v)) else f'{v:.4f}':>{width + 2}}"
                        for v in values)
        lines.append(f"{row:<20}{cells}")
    return "\n".join(lines)


def write_json(report: EvalReport, path: Path) -> None:
    try:
        path.write_text(json.dumps({"data": report.data, "columns": report.columns, "info": report.info,
                                    "noise": report.noise, "forced_embodiment_mismatches": report.forced},
                                   indent=2, default=float))
    except OSError as exc:
        raise DepthnavError(f"cannot write {path} ({exc.strerror}); choose a writable --json path") from None


def run(checkpoints: list[Path], data: Path, json_out: Path | None, force: bool,
        noise: str = "none", noise_seed: int | None = None) -> str:
    """`depthnav evaluate`: the table to print (and the JSON written when asked); ``noise`` is a
    comma-separated list of noise settings, ``noise_seed`` their seed (None: 0)."""
    seed = checked_noise_seed(noise_seed, noise)
    if json_out is not None:
        require_new_file(json_out, "--json", (".json",), (data, *checkpoints))
    specs = [s.strip() for s in noise.split(",") if s.strip()]
    report = evaluate(checkpoints, data, force=force, noises=specs, noise_seed=seed)
    text = format_table(report)
    if json_out is not None:
        write_json(report, json_out)
        text += f"\nmetrics written to {json_out}"
    return text
