"""Shared fixtures: a tiny real dataset generated once per session, and a CLI runner."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

try:  # torchvision segfaults when it is first imported after MuJoCo made an EGL context in the
    import torchvision  # noqa: F401  same process; the learning tests need it, so load it first
except ImportError:
    pass

from depthnav.config import GenerateConfig, load_config
from depthnav.generate.stage import generate

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "configs" / "generate_tiny.yaml"


def tiny_config(**overrides: object) -> GenerateConfig:
    """The tiny config with ``key=value`` overrides (dotted keys as in --set)."""
    return load_config(GenerateConfig, TINY, [f"{k.replace('__', '.')}={v}" for k, v in overrides.items()])


def assert_one_line_error(proc: subprocess.CompletedProcess, pattern: str, after_progress: bool = False) -> None:
    """The process failed with exactly one 'error: ...' line on stderr containing ``pattern`` and no
    traceback. With ``after_progress``, progress-bar lines may precede the error line."""
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.strip().splitlines() if line.strip()]
    if after_progress:  # a run that was under way: only its progress bars came first
        assert all("%|" in line for line in lines[:-1]), proc.stderr
        lines = lines[-1:]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: "), proc.stderr
    assert pattern in lines[0], lines[0]


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 30-sample train file made by the real pipeline (gl renderer, one worker)."""
    out = tmp_path_factory.mktemp("data") / "tiny.h5"
    generate(tiny_config(samples=30), out, workers=1, progress=False)
    return out


def dataset_arrays(path: Path) -> dict:
    """Every dataset in the HDF5 file ``path`` (virtual ones read through), by its path."""
    import h5py

    out: dict = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            out[name] = obj[()]
    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return out


def assert_same_arrays(a: Path, b: Path) -> None:
    """The two HDF5 files hold the same datasets with equal values (NaN equal to NaN)."""
    import numpy as np

    x, y = dataset_arrays(a), dataset_arrays(b)
    assert sorted(x) == sorted(y)
    for key in x:
        assert np.array_equal(x[key], y[key], equal_nan=x[key].dtype.kind == "f"), key


def run_cli(*args: str, env: dict[str, str] | None = None, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """Run `depthnav ARGS` in a fresh process; returns the completed process (text output)."""
    full_env = dict(os.environ)
    full_env.update(env or {})
    return subprocess.run([sys.executable, "-m", "depthnav.cli", *args], capture_output=True,
                          text=True, env=full_env, cwd=cwd, timeout=600)


@pytest.fixture(scope="session")
def tiny_val(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 20-sample held-out file (split test)."""
    out = tmp_path_factory.mktemp("data") / "tiny_val.h5"
    generate(tiny_config(samples=20, split="test"), out, workers=1, progress=False)
    return out


@pytest.fixture(scope="session")
def torch_home(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A TORCH_HOME whose hub cache holds a stand-in for the ImageNet AlexNet weights: a seeded
    random torchvision AlexNet saved under the real file name (these machines cannot download)."""
    import torch
    from torchvision.models import alexnet

    from depthnav.learn.weights import IMAGENET_FILE

    home = tmp_path_factory.mktemp("torch_home")
    (home / "hub" / "checkpoints").mkdir(parents=True)
    torch.manual_seed(123)
    torch.save(alexnet().state_dict(), home / "hub" / "checkpoints" / IMAGENET_FILE)
    return home


@pytest.fixture()
def imagenet_home(torch_home: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("TORCH_HOME", str(torch_home))
    return torch_home


def train_config(**overrides: object):
    """The tiny training config with overrides."""
    from depthnav.config import TrainConfig

    return load_config(TrainConfig, ROOT / "configs" / "train_tiny.yaml",
                       [f"{k.replace('__', '.')}={v}" for k, v in overrides.items()])


def forest_episode(cfg, world, planner, barrels, renderer: str = "gl", record: bool = True):
    """Run one episode of ``planner`` in the walled barrel forest around ``barrels`` (n, 4)."""
    from depthnav.navigate.episode import run_episode
    from depthnav.navigate.route import Route
    from depthnav.navigate.runner import scene_mjcf
    from depthnav.navigate.world import forest_world
    from depthnav.sensor import make_renderer

    scene = forest_world(cfg.forest, barrels)
    drawn = make_renderer(renderer, world.robot, world.camera, 0, scene_mjcf(scene, world))
    route = Route(scene, world.robot, cfg.planner.global_resolution, cfg.planner.lookahead,
                      cfg.planner.path_clearance)
    try:
        return run_episode(cfg, world, planner, drawn, scene, route, record)
    finally:
        drawn.close()
