"""The learning rate of each optimiser step: a linear warm-up, then constant or a cosine decay.

The rate is a function of the global step alone (and the run's length, for the cosine), so its
whole state is the step count: a resumed run recomputes it from the epoch it continues at and
steps exactly as the uninterrupted run did.
"""

from __future__ import annotations

import math

from depthnav.config import TrainConfig


def learning_rate(cfg: TrainConfig, step: int, total_steps: int) -> float:
    """The Adam learning rate of global step ``step`` (0-based) of a run of ``total_steps``.

    Warm-up: ``cfg.lr * (step + 1) / warmup_steps`` for the first ``warmup_steps`` steps.
    Then ``constant``: ``cfg.lr``; ``cosine``: ``cfg.lr * (1 + cos(pi * t)) / 2`` with ``t`` the
    fraction of the steps after the warm-up already taken (1 at the last step: the rate ends
    near 0, never below 0)."""
    warm = cfg.warmup_steps
    if step < warm:
        return cfg.lr * (step + 1) / warm
    if cfg.lr_schedule == "constant":
        return cfg.lr
    span = max(total_steps - warm, 1)
    t = min((step - warm) / span, 1.0)
    return cfg.lr * 0.5 * (1.0 + math.cos(math.pi * t))


def total_steps(cfg: TrainConfig, steps_per_epoch: int) -> int:
    """Optimiser steps of the whole run: epochs x steps per epoch."""
    return cfg.epochs * steps_per_epoch
