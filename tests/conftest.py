"""Shared fixtures: a tiny real dataset generated once per session, models trained and exported
from it once per session, and two CLI runners: :func:`cli` runs `depthnav ARGS` in this process
(what most checks of a command's output need) and :func:`run_cli` in a fresh one (for exit codes
of the console script itself, signals, locks held by another process, import-time environment)."""

from __future__ import annotations

import io
import os
import random
import signal
import subprocess
import sys
import tempfile
import traceback
import warnings
from contextlib import redirect_stderr, redirect_stdout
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
    """A 30-sample train file made by the real pipeline (the default analytic renderer, one worker)."""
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


_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGCHLD)


def _fresh_interpreter_warnings() -> None:
    """Warning filters and display as in a fresh `python` (pytest's record them instead): a
    warning a command lets through reaches its stderr, where the checks of its output see it."""
    warnings.resetwarnings()
    for category in (ResourceWarning, ImportWarning, PendingDeprecationWarning, DeprecationWarning):
        warnings.simplefilter("ignore", category)
    warnings.filterwarnings("default", category=DeprecationWarning, module="__main__")

    def show(message, category, filename, lineno, file=None, line=None):
        (file or sys.stderr).write(warnings.formatwarning(message, category, filename, lineno, line))
    warnings.showwarning = show


def cli(*args: str, env: dict[str, str] | None = None, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """Run `depthnav ARGS` in this process through the console entry point (``depthnav.cli.main``)
    and return what :func:`run_cli` would: the exit code and the text written to stdout and stderr.

    The output is caught at the file descriptors, so what C code and child processes write is
    caught too, in order with Python's own. An exception that escapes the CLI is printed as a
    traceback with exit code 1, as the interpreter would. Everything a run changes for the whole
    process is put back afterwards: the environment (``env`` is set for the run only), the working
    directory, the signal handlers and mask the CLI sets (SIGTERM, the SIGINT it holds after a run,
    SIGCHLD), sys.unraisablehook, warning filters (a fresh interpreter's during the run), torch's
    thread count, the global random states and the CLI's error bookkeeping."""
    import numpy as np

    import depthnav.cli as cli_module
    from depthnav import cli_errors, errors

    torch = sys.modules.get("torch")
    saved_env = {key: os.environ.get(key) for key in (env or {})}
    saved_signals = {sig: signal.getsignal(sig) for sig in _SIGNALS}
    saved_mask = signal.pthread_sigmask(signal.SIG_BLOCK, [])
    saved_hook, saved_argv, saved_cwd = sys.unraisablehook, sys.argv, os.getcwd()
    saved_state = (list(cli_errors._REDELIVERED), list(errors._OPENED), random.getstate(), np.random.get_state())
    saved_torch = (torch.get_num_threads(), torch.random.get_rng_state()) if torch is not None else None
    code = 0
    with tempfile.TemporaryFile() as out_file, tempfile.TemporaryFile() as err_file:
        sys.stdout.flush()
        sys.stderr.flush()
        saved_fds = os.dup(1), os.dup(2)
        try:
            os.dup2(out_file.fileno(), 1)
            os.dup2(err_file.fileno(), 2)
            streams = [io.TextIOWrapper(io.FileIO(fd, "w", closefd=False), encoding="utf-8", errors="replace",
                                        write_through=True) for fd in (1, 2)]
            for key, value in (env or {}).items():
                os.environ[key] = value
            os.chdir(cwd)
            sys.argv = ["depthnav", *args]
            with redirect_stdout(streams[0]), redirect_stderr(streams[1]), warnings.catch_warnings():
                _fresh_interpreter_warnings()
                try:
                    cli_module.main()
                except SystemExit as exc:
                    if exc.code is None or isinstance(exc.code, int):
                        code = exc.code or 0
                    else:  # the interpreter prints a non-integer exit status and exits 1
                        print(exc.code, file=sys.stderr)
                        code = 1
                except Exception:  # what the interpreter would print before exiting 1
                    traceback.print_exc()
                    code = 1
                finally:
                    for stream in streams:
                        stream.flush()
        finally:
            os.dup2(saved_fds[0], 1)
            os.dup2(saved_fds[1], 2)
            for fd in saved_fds:
                os.close(fd)
            os.chdir(saved_cwd)
            sys.argv, sys.unraisablehook = saved_argv, saved_hook
            for key, value in saved_env.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value
            for sig, handler in saved_signals.items():
                signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
            signal.pthread_sigmask(signal.SIG_SETMASK, saved_mask)
            cli_errors._REDELIVERED[:], errors._OPENED[:] = saved_state[0], saved_state[1]
            random.setstate(saved_state[2])
            np.random.set_state(saved_state[3])
            if saved_torch is not None:
                torch.set_num_threads(saved_torch[0])
                torch.random.set_rng_state(saved_torch[1])
        out_file.seek(0)
        err_file.seek(0)
        stdout = out_file.read().decode("utf-8", errors="replace")
        stderr = err_file.read().decode("utf-8", errors="replace")
    return subprocess.CompletedProcess(["depthnav", *args], code, stdout, stderr)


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


class CompactRuns:
    """One-epoch compact runs on the tiny files, one per head, trained when first asked for and
    shared by the whole session, with their TorchScript exports (verified on the held-out file).
    Read them; copy a run (:meth:`copy`) before anything that may change it."""

    def __init__(self, root: Path, data: Path, val: Path) -> None:
        self.root, self.data, self.val = root, data, val

    def run(self, head: str = "collision_free") -> Path:
        """The run directory of ``train --arch compact --epochs 1 --head HEAD`` (train_tiny.yaml)."""
        out = self.root / head
        if not (out / "best.pt").is_file():
            from depthnav.learn.train import train

            train(train_config(head=head, arch="compact", epochs=1), self.data, self.val, out, progress=False)
        return out

    def checkpoint(self, head: str = "collision_free") -> Path:
        return self.run(head) / "best.pt"

    def model(self, head: str = "collision_free") -> Path:
        """The run's best.pt exported to TorchScript."""
        out = self.root / f"{head}.pt"
        if not out.is_file():
            from depthnav.deploy.export import export

            export(self.checkpoint(head), out, "torchscript", self.val)
        return out

    def copy(self, head: str, to: Path) -> Path:
        """A private copy of the run directory at ``to``, as if it had been trained there."""
        import shutil

        shutil.copytree(self.run(head), to)
        return to


@pytest.fixture(scope="session")
def compact_runs(tmp_path_factory: pytest.TempPathFactory, tiny_dataset: Path, tiny_val: Path) -> CompactRuns:
    return CompactRuns(tmp_path_factory.mktemp("compact_runs"), tiny_dataset, tiny_val)


@pytest.fixture(scope="session")
def model(compact_runs: CompactRuns) -> Path:
    """The session's compact collision-free model, exported to TorchScript (the deploy tests')."""
    return compact_runs.model("collision_free")


@pytest.fixture(scope="session")
def images(tiny_val: Path):
    """(3, H, W) float32: the first held-out depth images, metres (NaN: no return)."""
    import h5py
    import numpy as np

    with h5py.File(tiny_val) as f:
        return f["depth"][:3].astype(np.float32)


def forest_episode(cfg, embodiment, planner, barrels, renderer: str = "gl", record: bool = True):
    """Run one episode of ``planner`` in the walled barrel forest around ``barrels`` (n, 4)."""
    from depthnav.navigate.episode import run_episode
    from depthnav.navigate.routing.route import Route
    from depthnav.navigate.drive_parts import scene_mjcf
    from depthnav.navigate.worlds.forest import forest_world
    from depthnav.sensor import make_renderer

    scene = forest_world(cfg.forest, barrels)
    drawn = make_renderer(renderer, embodiment.robot, embodiment.camera, 0, scene_mjcf(scene, embodiment))
    route = Route(scene, embodiment.robot, cfg.planner.route)
    try:
        return run_episode(cfg, embodiment, planner, drawn, scene, route, record)
    finally:
        drawn.close()
