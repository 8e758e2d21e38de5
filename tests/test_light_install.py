"""The light install (`pip install -e .`, no torch): every command that needs PyTorch says so in
one line naming the extra, and generation and `inspect` still work.

Each command runs in a real subprocess whose torch and torchvision are made unimportable
(``sys.modules[name] = None``: ``import torch`` then raises ModuleNotFoundError, as it does
where torch is not installed).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT, TINY

NO_TORCH = ("import sys; sys.modules['torch'] = None; sys.modules['torchvision'] = None; "
            "sys.argv = ['depthnav', *sys.argv[1:]]; from depthnav.cli import main; main()")


def run_without_torch(*args: str) -> subprocess.CompletedProcess:
    """`depthnav ARGS` in a fresh process that cannot import torch."""
    return subprocess.run([sys.executable, "-c", NO_TORCH, *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=300)


def assert_needs_pytorch(proc: subprocess.CompletedProcess) -> None:
    """Exactly one line, naming PyTorch and the extra, no traceback, a non-zero exit."""
    assert proc.returncode != 0, proc.stdout
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: "), lines[0]
    assert "PyTorch" in lines[0] and "pip install 'depthnav[learn]'" in lines[0], lines[0]


@pytest.fixture()
def files(tmp_path: Path) -> dict[str, Path]:
    """Inputs that exist (their content is never reached: torch is needed first)."""
    paths = {"model": tmp_path / "model.pt", "ckpt": tmp_path / "last.pt", "data": tmp_path / "data.h5"}
    for path in paths.values():
        path.write_bytes(b"not read")
    return paths


@pytest.mark.parametrize("command", [
    ["train", "--data", "{data}", "--val", "{data}", "--out", "{tmp}/run"],
    ["evaluate", "--checkpoint", "{ckpt}", "--data", "{data}"],
    ["export", "--checkpoint", "{ckpt}", "--out", "{tmp}/m.pt"],
    ["predict", "{data}:0", "--model", "{model}"],
    ["navigate", "--model", "{model}", "--planners", "learned_to_goal", "--barrels", "3", "--scenes", "1",
     "--out", "{tmp}/nav"],
    ["bench", "train"],
    ["bench", "export"],
    ["bench", "ddp"],
    ["bench", "navigate"],
], ids=lambda c: " ".join(c[:2]) if c[0] == "bench" else c[0])
def test_a_command_that_needs_torch_says_so_in_one_line(command, files, tmp_path):
    args = [a.format(tmp=tmp_path, **files) for a in command]
    assert_needs_pytorch(run_without_torch(*args))
    assert not (tmp_path / "run").exists() and not (tmp_path / "nav").exists()


def test_generate_and_inspect_work_without_torch(tmp_path):
    out = tmp_path / "light.h5"
    made = run_without_torch("generate", "--config", str(TINY), "--samples", "4", "--renderer", "raycast",
                             "--out", str(out))
    assert made.returncode == 0, made.stderr
    png = tmp_path / "sample.png"
    shown = run_without_torch("inspect", str(out), "--png", str(png), "--index", "1")
    assert shown.returncode == 0, shown.stderr
    assert "4 samples" in shown.stdout and png.is_file()
