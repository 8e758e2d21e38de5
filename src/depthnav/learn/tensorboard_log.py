"""TensorBoard logging for a training run: tags grouped as train/, val/, perf/ and images/.

Every tag is logged against the global training step (epoch-level tags at the end of their
epoch), so a resumed run purges and continues the same curves.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from depthnav.camera import angle_columns
from depthnav.config import CameraConfig, TrainConfig, to_dict
from depthnav.dataset import DEPTH
from depthnav.learn.data import DatasetMeta

SCALARS = ("accuracy", "precision", "recall", "f1", "roc_auc", "top1_precision", "top3_precision",
           "top5_precision", "top7_precision", "top5_any_free", "top1_accuracy", "top5_accuracy",
           "angle_mae", "mae", "best_top1_accuracy", "best_angle_mae")


def draw_angles(depth: np.ndarray, truth: np.ndarray, predicted: np.ndarray, camera: CameraConfig,
                angles: np.ndarray) -> np.ndarray:
    """A (3, H + 12, W) uint8 picture: the depth image (grey, NaN black), then two strips where
    each angle's cell sits at the image column it heads towards: true per-angle value on top
    (green = free / best, red = not), predicted value below (brightness = confidence)."""
    h, w = depth.shape
    grey = np.nan_to_num(1.0 - (depth - camera.min_range) / (camera.max_range - camera.min_range),
                         nan=0.0).clip(0, 1)
    img = np.zeros((3, h + 12, w), np.float32)
    img[:, :h] = grey
    cols = np.clip(np.round(angle_columns(angles, camera)).astype(int), 0, w - 1)
    for j, u in enumerate(cols):
        img[:, h:h + 6, max(u - 1, 0):u + 2] = np.array([0.1, 0.9, 0.1] if truth[j] else [0.9, 0.1, 0.1])[:, None, None]
        img[:, h + 6:, max(u - 1, 0):u + 2] = float(predicted[j])
    return (img * 255).astype(np.uint8)


def file_labels(paths: list[str]) -> list[str]:
    """A TensorBoard label per file: its stem, with ``_2``, ``_3``... for stems already used."""
    labels: list[str] = []
    for path in paths:
        stem, n = Path(path).stem, 1
        label = stem
        while label in labels:
            n += 1
            label = f"{stem}_{n}"
        labels.append(label)
    return labels


class RunLogger:
    def __init__(self, log_dir: Path, cfg: TrainConfig, steps_per_epoch: int, start_epoch: int) -> None:
        from torch.utils.tensorboard import SummaryWriter  # tensorboard: heavy, and only for training

        self.cfg, self.steps = cfg, steps_per_epoch
        self.writer = SummaryWriter(str(log_dir), purge_step=start_epoch * steps_per_epoch or None)
        if start_epoch == 0:
            self.writer.add_text("config", "```\n" + str(to_dict(cfg)) + "\n```", 0)
        self._images: np.ndarray | None = None

    def step(self, global_step: int, loss: float) -> None:
        self.writer.add_scalar("train/loss_step", loss, global_step)

    def epoch(self, record: dict[str, Any], outputs: np.ndarray, val: DatasetMeta, targets: np.ndarray) -> None:
        step = (record["epoch"] + 1) * self.steps
        w = self.writer
        w.add_scalar("train/loss", record["train_loss"], step)
        w.add_scalar("val/loss", record["val_loss"], step)
        w.add_scalar("train/lr", record["lr"], step)
        w.add_scalar("perf/train_samples_per_s", record["samples_per_s"], step)
        w.add_scalar("perf/epoch_seconds", record["epoch_seconds"], step)
        self._metrics("val", record["metrics"], step)
        by_file = record.get("val_by_file", {})
        if len(by_file) > 1:  # val/ holds the first file's; each file's under val_by_file/STEM/
            for label, entry in zip(file_labels(list(by_file)), by_file.values()):
                w.add_scalar(f"val_by_file/{label}/loss", entry["val_loss"], step)
                self._metrics(f"val_by_file/{label}", entry["metrics"], step)
        n = min(self.cfg.log_images, len(outputs))
        if n == 0:
            return
        if self._images is None:
            with h5py.File(val.path, "r") as f:
                self._images = f[DEPTH][:n]
        angles = val.angles
        pictures = []
        for i in range(n):
            truth, pred = self._per_angle(outputs[i], targets[i], angles)
            pictures.append(draw_angles(self._images[i], truth, pred, val.embodiment.camera, angles))
        w.add_images("images/val_true_top_pred_bottom", np.stack(pictures), step, dataformats="NCHW")

    def _metrics(self, prefix: str, metrics: dict[str, Any], step: int) -> None:
        for key in SCALARS:
            value = metrics.get(key)
            if value is not None and not (isinstance(value, float) and math.isnan(value)):
                self.writer.add_scalar(f"{prefix}/{key}", value, step)

    def _per_angle(self, output: Any, target: Any, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        head = self.cfg.head
        if head == "collision_free":
            return np.asarray(target).astype(bool), np.asarray(output)
        if head == "best_angle":
            truth = np.zeros(len(angles), bool)
            truth[int(target)] = True
            return truth, np.asarray(output) / max(float(np.max(output)), 1e-9)
        truth = np.isclose(angles, float(target))
        return truth, (np.abs(angles - float(output)) == np.abs(angles - float(output)).min()).astype(float)

    def close(self, result: Any) -> None:
        if result.history:
            last = result.history[-1]
            hparams = {k: v for k, v in to_dict(self.cfg).items() if isinstance(v, (int, float, str, bool))}
            metrics = {f"hparam/{k}": float(v) for k, v in last["metrics"].items()
                       if k in SCALARS and isinstance(v, float) and not math.isnan(v)}
            metrics["hparam/val_loss"] = float(last["val_loss"])
            self.writer.add_hparams(hparams, metrics, run_name="hparams")
        self.writer.close()
