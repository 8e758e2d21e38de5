"""Checkpoints: everything needed to resume training or rebuild the model without the data.

A checkpoint is a dict saved with ``torch.save`` holding only tensors and plain Python values
(so it loads with ``weights_only=True``): the model and optimiser state, the epoch, the CPU RNG
state, the resolved TrainConfig (YAML), the training data's full generation config (YAML: the
robot, camera, scene, trajectory and labels the model was trained for), its normalisation stats
(merged over every training file), the angle grid, the label choice and threshold, the
training-set prior (the trivial baseline), the training files (``datasets``: path, seed, split,
samples and weight each; ``dataset``: the first), the held-out files (``val_datasets``;
``val_dataset``: the first, which chooses ``best.pt``), the learning-rate schedule, validation
metrics and provenance.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from depthnav.config import GenerateConfig, TrainConfig, from_dict
from depthnav.errors import DepthnavError
from depthnav.learn.model import DepthNavNet
from depthnav.learn.preprocess import Preprocess
from depthnav.paths import require_input_file, saved_torch_kind, zip_damage

FORMAT = "depthnav.checkpoint"
VERSION = 2
"""Version 2 added ``generation``, the training data's generation config."""


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Write atomically: a crash mid-save leaves the previous checkpoint intact."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"format": FORMAT, "version": VERSION, **payload}, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Load and check a depthnav checkpoint, or raise a one-line DepthnavError."""
    path = require_input_file(path, "checkpoint", "train one with `depthnav train`",
                              f"give a checkpoint file such as {Path(path) / 'best.pt'}")
    if saved_torch_kind(path) == "model":
        raise DepthnavError(f"{path} is an exported model, not a checkpoint; give the run's best.pt or last.pt")
    damage = zip_damage(path)
    if damage is not None:
        raise DepthnavError(f"checkpoint {path} is damaged ({damage}); use another checkpoint (last.pt or "
                            "best.pt) or retrain")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # damaged zip, pickle or tensor data
        raise DepthnavError(f"checkpoint {path} is corrupt or truncated ({type(exc).__name__}); "
                            "use another checkpoint (last.pt or best.pt) or retrain") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise DepthnavError(f"{path} is not a depthnav checkpoint; give one written by `depthnav train`")
    if ckpt.get("version") != VERSION:
        raise DepthnavError(f"checkpoint {path} has format version {ckpt.get('version')}, this depthnav "
                            f"reads {VERSION}; retrain with this version")
    return ckpt


LEGACY_SETTINGS = {"lr_schedule": "constant", "warmup_steps": 0}
"""What a checkpoint written before these settings existed trained with (so it resumes as it ran)."""


def checkpoint_config(ckpt: dict[str, Any]) -> TrainConfig:
    """The resolved training config stored in a checkpoint."""
    return from_dict(TrainConfig, {**LEGACY_SETTINGS, **yaml.safe_load(ckpt["config"])})


def checkpoint_embodiment(ckpt: dict[str, Any]) -> GenerateConfig:
    """The generation config of the data the checkpoint was trained on."""
    return from_dict(GenerateConfig, yaml.safe_load(ckpt["generation"]))


def model_from_checkpoint(ckpt: dict[str, Any]) -> DepthNavNet:
    """Rebuild the trained network (preprocessing included) from a checkpoint, in eval mode."""
    cfg = checkpoint_config(ckpt)
    stats = ckpt["stats"]
    model = build_model(cfg, stats["mean"].numpy(), stats["std"].numpy(),
                        stats["valid_fraction"].numpy(), len(ckpt["angles"]), None)
    model.load_state_dict(ckpt["model"])
    return model.eval()


def untrained_model(arch: str, head: str, embodiment: GenerateConfig) -> DepthNavNet:
    """A freshly initialised network for ``embodiment``'s camera and angle grid, normalising with
    placeholder stats (mean 2.5 m, std 1 m, every pixel valid): for benchmarks, whose timings do
    not depend on the weights or the stats."""
    h, w = embodiment.camera.height, embodiment.camera.width
    cfg = TrainConfig(arch=arch, head=head, weights="none")  # type: ignore[arg-type]
    return build_model(cfg, np.full((h, w), 2.5), np.ones((h, w)), np.ones((h, w)),
                       embodiment.trajectory.n_angles, None).eval()


def build_model(cfg: TrainConfig, mean: np.ndarray, std: np.ndarray, valid_fraction: np.ndarray,
                n_angles: int, state: dict[str, torch.Tensor] | None) -> DepthNavNet:
    """The network ``cfg`` describes, normalising with the given (H, W) stats."""
    alex = cfg.arch == "alexnet"
    pre = Preprocess(mean, std, valid_fraction, cfg.preprocess, resize=alex, channels=3 if alex else 1)
    return DepthNavNet(cfg.arch, cfg.head, n_angles, pre, cfg.neck_width, cfg.dropout, state)
