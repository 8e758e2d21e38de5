"""The learning-rate schedule: its closed form, and a resumed warm-up that steps as the uninterrupted one."""

import math

import pytest
import torch

from conftest import train_config
from depthnav.learn.checkpoint import load_checkpoint
from depthnav.learn.schedule import learning_rate
from depthnav.learn.train import train


def test_warm_up_then_constant_or_cosine():
    constant = train_config(lr=0.01, warmup_steps=4)
    assert [learning_rate(constant, s, 100) for s in range(6)] == pytest.approx([0.0025, 0.005, 0.0075, 0.01, 0.01, 0.01])
    cosine = train_config(lr=0.01, warmup_steps=4, lr_schedule="cosine")
    assert learning_rate(cosine, 4, 104) == pytest.approx(0.01)  # the decay starts at the peak
    assert learning_rate(cosine, 54, 104) == pytest.approx(0.005)  # half-way: half the peak
    assert learning_rate(cosine, 103, 104) == pytest.approx(0.005 * (1 + math.cos(math.pi * 99 / 100)))
    assert learning_rate(train_config(lr=0.01), 0, 1) == 0.01  # the defaults: constant, no warm-up


def test_a_resumed_warm_up_equals_the_uninterrupted_one(tmp_path, tiny_dataset, tiny_val):
    """train_tiny: 2 steps an epoch, so a 3-step warm-up runs into the resumed epoch."""
    straight, split = tmp_path / "straight", tmp_path / "split"
    train(train_config(arch="compact", epochs=3, warmup_steps=3), tiny_dataset, tiny_val, straight, progress=False)
    train(train_config(arch="compact", epochs=1, warmup_steps=3), tiny_dataset, tiny_val, split, progress=False)
    result = train(train_config(arch="compact", epochs=3, warmup_steps=3), tiny_dataset, tiny_val, split,
                   resume=True, progress=False)
    assert [r["lr"] for r in result.history] == [1e-3, 1e-3]
    a, b = load_checkpoint(straight / "last.pt"), load_checkpoint(split / "last.pt")
    assert all(torch.equal(a["model"][key], b["model"][key]) for key in a["model"])
    assert a["schedule"] == b["schedule"] == {"lr_schedule": "constant", "warmup_steps": 3, "total_steps": 6, "step": 6}
