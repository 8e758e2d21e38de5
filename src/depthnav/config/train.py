"""The training stage's config: network, head, optimiser and preprocessing."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from depthnav.config.loader import non_negative, positive
from depthnav.config.noise import resolve_noise
from depthnav.errors import ConfigError


@dataclass
class PreprocessConfig:
    """How raw metric depth becomes network input (baked into exported models)."""

    fill: float = 5.0
    """Depth given to NaN pixels before normalisation, metres (no return: as far as the range)."""
    min_std: float = 0.01
    """Floor on the per-pixel std used for normalisation, metres (pixels that never vary)."""
    input_size: int = 227
    """Side of the square AlexNet input, pixels (the compact network keeps 140x120)."""

    def validate(self, prefix: str) -> None:
        positive(self, "min_std", prefix)
        if not 0.0 <= self.fill <= 20.0:
            raise ConfigError(f"{prefix}fill ({self.fill}) must be a depth in [0, 20] m (the sensor's reach; "
                              "no return reads as far away)")
        positive(self, "input_size", prefix)


@dataclass
class TrainConfig:
    """Everything `depthnav train` needs; stored in every checkpoint."""

    head: Literal["regression", "best_angle", "collision_free"] = "collision_free"
    """Output mapping: departure-angle regression, best-angle classes, or 51 binary classifiers."""
    arch: Literal["alexnet", "compact", "compact_small"] = "alexnet"
    """The paper's ImageNet AlexNet, or a small network trained from scratch at 140x120
    (compact_small: the compact network with half the channels, for sub-millisecond inference)."""
    labels: Literal["perception", "world"] = "perception"
    """Which checker's distances become targets (the paper's: perception)."""
    weights: str = "imagenet"
    """AlexNet initial weights: imagenet (torch hub cache), none (random), or a state-dict path."""
    epochs: int = 35
    """Training epochs (the paper's loss levelled off after about 35)."""
    batch_size: int = 64
    """Training batch size. 64 gives a 2,000-sample file 32 optimiser steps an epoch, enough to
    learn in a few epochs; the paper's 600 takes 4 there (and learns only the prior), so keep it
    for paper-sized data (tens of thousands of samples)."""
    eval_batch_size: int = 256
    """Batch size for evaluation and feature caching."""
    lr: float = 1e-3
    """Adam learning rate (the peak, under a schedule)."""
    lr_schedule: Literal["constant", "cosine"] = "constant"
    """How the learning rate moves after the warm-up: constant, or cosine (half a cosine from
    lr down to 0 over the run's epochs; a resumed run that changes --epochs stretches the rest
    of the decay over the new total)."""
    warmup_steps: int = 0
    """Optimiser steps over which the learning rate rises linearly from lr / warmup_steps to lr
    (0: none)."""
    weight_decay: float = 0.0
    """Adam weight decay."""
    neck_width: int = 1024
    """Width of the layer before the head (the paper's '1024xK' last layer)."""
    dropout: float = 0.5
    """Dropout before the neck and the head (as in AlexNet's classifier)."""
    freeze_backbone: bool = False
    """Train only the neck and head on cached backbone features (fast on CPU)."""
    tie_tolerance: float = 0.05
    """Distances within this of the greatest count as tied for the best angle, metres."""
    seed: int = 0
    """Seed of initialisation, shuffling and dropout."""
    num_workers: int = 0
    """DataLoader worker processes (each opens the HDF5 file itself); used only when the images
    are read from the file, not when they are in memory."""
    memory_budget_mb: int = 4096
    """The training and validation images are decompressed once into memory when together they
    take at most this many MiB as float32 (10,000 140x120 images: 641 MiB); larger datasets are
    read from the HDF5 file batch by batch. 0: always read from the file."""
    device: Literal["auto", "cpu", "cuda"] = "auto"
    """auto: CUDA with mixed precision when present, else CPU."""
    log_images: int = 4
    """Validation images drawn to TensorBoard each epoch."""
    augment: str = "none"
    """Depth-sensor noise applied on the fly to the training images: a preset (none, kinect,
    kinect_heavy) or a noise YAML file (see :mod:`depthnav.config.noise`); drawn afresh for each
    sample and epoch from the run seed; the labels stay the clean scene's. Validation stays clean."""
    few_steps_warning: int = 100
    """A fresh run that will take fewer optimiser steps than this in all (epochs x ceil(samples /
    batch_size)) warns, in one line, that it is too short to learn. Measured on 2,000 samples,
    6 epochs, compact: 24 steps (batch 600) learn only the prior (ROC AUC 0.68), 96 (batch 128)
    reach 0.96, 192 (batch 64) 0.99. 0: never warn."""
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)

    def validate(self) -> None:
        for name in ("epochs", "batch_size", "eval_batch_size", "lr", "neck_width"):
            positive(self, name, "")
        for name, most in (("epochs", 100_000), ("neck_width", 65_536), ("num_workers", 64),
                           ("batch_size", 1_000_000), ("eval_batch_size", 1_000_000), ("warmup_steps", 1_000_000)):
            if getattr(self, name) > most:
                raise ConfigError(f"{name} must be at most {most}; got {getattr(self, name)}")
        for name in ("weight_decay", "tie_tolerance", "seed", "num_workers", "log_images", "memory_budget_mb",
                     "warmup_steps", "few_steps_warning"):
            non_negative(self, name, "")
        if not self.lr >= 1e-8:  # too small to move the weights (too large is caught as a NaN loss)
            raise ConfigError(f"lr must be at least 1e-8 (Adam; the paper's is 1e-3); got {self.lr}")
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"dropout must be in [0, 1); got {self.dropout}")
        if self.freeze_backbone and self.arch != "alexnet":
            raise ConfigError("freeze_backbone needs arch alexnet (the compact network has no "
                              "pretrained backbone); drop --freeze-backbone or use --arch alexnet")
        self.preprocess.validate("preprocess.")
        if resolve_noise(self.augment, "augment").active and self.freeze_backbone:
            raise ConfigError("augment needs full training (the frozen backbone's features are cached once, "
                              "clean); drop --freeze-backbone or --augment")
