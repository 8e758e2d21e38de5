"""`torchrun ... depthnav train`: two gloo processes with global batch B against one process with
batch B, and the sampler's split of each global batch."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from conftest import ROOT, cli
from torch.utils.data import TensorDataset

from depthnav.learn.checkpoint import load_checkpoint
from depthnav.learn.data import make_loader
from depthnav.learn.distributed import RankBatches, Ranks, share

BIN = Path(sys.executable).parent


def test_ranks_share_exactly_the_one_process_batches():
    n, batch = 30, 8
    one = list(RankBatches(n, batch, 17, Ranks()))
    # The one-process batches are those of train's own shuffling loader with that generator.
    loader = make_loader(TensorDataset(torch.arange(n)), batch, shuffle=True, generator=torch.Generator().manual_seed(17))
    assert one == [b[0].tolist() for b in loader]
    for world in (2, 3):
        parts = [list(RankBatches(n, batch, 17, Ranks(r, world))) for r in range(world)]
        assert all(len(p) == len(one) == len(RankBatches(n, batch, 17, Ranks(r, world))) for r, p in enumerate(parts))
        for j, whole in enumerate(one):
            assert sum((p[j] for p in parts), []) == whole  # consecutive shares, in rank order
            assert max(len(p[j]) for p in parts) - min(len(p[j]) for p in parts) <= 1
    assert share(list(range(5)), Ranks(1, 2)) == [3, 4] and share(list(range(5)), Ranks(0, 2)) == [0, 1, 2]
    assert len(list(RankBatches(17, 8, 0, Ranks(0, 2)))) == 2  # a last batch of one sample: dropped at 2 ranks


@pytest.mark.xdist_group("torchrun")
@pytest.mark.skipif(shutil.which("torchrun", path=str(BIN)) is None, reason="torchrun comes with torch")
@pytest.mark.parametrize("frozen", [False, True])
def test_two_gloo_processes_end_with_the_weights_of_one(tmp_path, tiny_dataset, tiny_val, frozen):
    """AlexNet has no BatchNorm (whose statistics stay per rank on the CPU) and dropout is off,
    so the two runs differ only in the order float32 gradients are summed (and, frozen, in which
    rank cached which image's features). Tolerance: Adam divides each gradient by its running
    RMS, so a weight whose gradient is within float rounding of zero (a dead ReLU's) can step by
    up to lr = 1e-3 either way; all but a few in a million weights agree to 1e-5, none differs
    by more than the 4 steps' 4 lr, and the losses agree to 1e-5 relative."""
    common = ["--data", str(tiny_dataset), "--val", str(tiny_val), "--config", str(ROOT / "configs" / "train_tiny.yaml"),
              "--arch", "alexnet", "--weights", "none", "--epochs", "1", "--batch-size", "8", "--set", "dropout=0",
              "--seed", "3", *(["--freeze-backbone"] if frozen else [])]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PATH": f"{BIN}:{os.environ.get('PATH', '')}"}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the one-process run in this process, with the one thread each rank has
    try:
        one = cli("train", *common, "--out", str(tmp_path / "one"))
    finally:
        torch.set_num_threads(threads)
    assert one.returncode == 0, one.stderr[-2000:]
    two = subprocess.run([str(BIN / "torchrun"), "--standalone", "--nproc-per-node", "2", "--no-python",
                          str(BIN / "depthnav"), "train", *common, "--out", str(tmp_path / "two")],
                         capture_output=True, text=True, env=env, timeout=600)
    assert two.returncode == 0, two.stderr[-3000:]
    assert two.stdout.count("trained 1 epochs") == 1  # rank 0 alone prints
    a, b = (load_checkpoint(tmp_path / d / "last.pt") for d in ("one", "two"))
    gaps = torch.cat([(a["model"][k].float() - b["model"][k].float()).abs().ravel() for k in a["model"]])
    assert float((gaps > 1e-5).float().mean()) < 1e-5 and float(gaps.max()) <= 4e-3
    assert float(gaps.median()) < 1e-7
    for key in ("train_loss", "val_loss"):
        assert a["metrics"][key] == pytest.approx(b["metrics"][key], rel=1e-5)
    assert sorted(p.name for p in (tmp_path / "two").iterdir()) == ["best.pt", "last.pt", "tb"]


@pytest.mark.xdist_group("torchrun")
@pytest.mark.skipif(shutil.which("torchrun", path=str(BIN)) is None, reason="torchrun comes with torch")
def test_a_resumed_torchrun_run_ends_as_the_uninterrupted_one(tmp_path, tiny_dataset, tiny_val):
    """Two epochs at once against one epoch, then --resume to two, both on 2 gloo processes
    (compact network, dropout off: every rank's random state is then irrelevant)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}

    def torchrun(out: Path, epochs: int, *extra: str) -> None:
        done = subprocess.run([str(BIN / "torchrun"), "--standalone", "--nproc-per-node", "2", "--no-python",
                               str(BIN / "depthnav"), "train", "--data", str(tiny_dataset), "--val", str(tiny_val),
                               "--config", str(ROOT / "configs" / "train_tiny.yaml"), "--arch", "compact",
                               "--epochs", str(epochs), "--batch-size", "8", "--set", "dropout=0", "--out", str(out),
                               *extra], capture_output=True, text=True, env=env, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]

    torchrun(tmp_path / "whole", 2)
    torchrun(tmp_path / "parts", 1)
    torchrun(tmp_path / "parts", 2, "--resume")
    a, b = (load_checkpoint(tmp_path / d / "last.pt") for d in ("whole", "parts"))
    assert int(a["epoch"]) == int(b["epoch"]) == 1
    for key in a["model"]:
        assert torch.allclose(a["model"][key].float(), b["model"][key].float(), atol=1e-6), key
