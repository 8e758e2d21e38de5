"""Workers that leave no trace, and stops that come at once: real processes, real signals.

- A parent killed with SIGKILL (generate, navigate with --workers 2; at start-up and mid-run)
  leaves pool workers that exit within a few seconds without printing, and the rerun with
  --resume still finishes.
- A worker killed alone (generate, navigate with --workers 2) stops the run at once with one
  line naming the worker and the signal; the rerun finishes.
- A huge --samples starts rendering at once (no start-up scan over its 10 million block paths)
  and SIGTERM ends it within a few seconds at any point, with the one-line interrupted message.
- A DataLoader worker whose request the main process drops (as when a signal stops it mid
  transfer) prints nothing.
- A training file that becomes unreadable mid-run is named, not the checkpoint or --val file
  last opened; one whose object headers are damaged is one line, not h5py's KeyError.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import pytest

from conftest import ROOT, TINY, assert_one_line_error, cli, tiny_config
from depthnav.generate.partial import partial_dir
from depthnav.generate.stage import generate

NAV_FAST = ["--planners", "exhaustive", "--barrels", "3", "--renderer", "raycast",
            "--set", "planner.exhaustive.angles=20", "--set", "planner.dwa.turn_rates=2"]
TRAIN_TINY = ROOT / "configs" / "train_tiny.yaml"


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # a background job's SIGINT is ignored; a user's is not


def _start(*args: str) -> subprocess.Popen:
    """`depthnav ARGS` in its own process group, stderr caught (its workers write there too)."""
    return subprocess.Popen([sys.executable, "-m", "depthnav.cli", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, preexec_fn=_default_sigint,
                            start_new_session=True)


def _reap(proc: subprocess.Popen) -> None:
    """After a failed check: kill what is left of the run's process group."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()


def _wait_for(condition: Callable[[], bool], timeout: float = 90.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "the run never got there"
        time.sleep(0.02)


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (Linux: /proc/PID/task/TID/children)."""
    found: set[int] = set()
    todo = [pid]
    while todo:
        for children in Path(f"/proc/{todo.pop()}/task").glob("*/children"):
            try:
                kids = {int(k) for k in children.read_text().split()}
            except OSError:
                continue
            todo += sorted(kids - found)
            found |= kids
    return found


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def _spawned_workers(pid: int) -> list[int]:
    """The pool workers of ``pid`` that have started (their interpreters run multiprocessing's spawn)."""
    found = []
    for child in sorted(_descendants(pid)):
        try:
            if b"spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes():
                found.append(child)
        except OSError:
            continue
    return found


def _kill(proc: subprocess.Popen) -> str:
    """SIGKILL the parent alone; what it and its workers wrote to stderr, once every worker has
    gone (each holds that stderr: it reads to its end when the last one exits)."""
    workers = _descendants(proc.pid)
    proc.kill()
    killed = time.monotonic()
    _, err = proc.communicate(timeout=30)
    _wait_for(lambda: not any(_alive(w) for w in workers), timeout=10)
    gone = time.monotonic() - killed
    assert workers and gone < 5.0, f"{len(workers)} workers, gone after {gone:.1f} s"
    return err


def _quiet(err: str) -> None:
    """Nothing but progress bars: no traceback, no error, no warning (the resource tracker's
    about the locks of a killed parent included)."""
    lines = [line for line in err.replace("\r", "\n").splitlines() if line.strip() and "%|" not in line]
    assert not lines, "\n".join(lines[-30:])


def _blocks(out: Path) -> list[Path]:
    return sorted(partial_dir(out).glob("block_*.npz"))


def _last_line(err: str) -> str:
    lines = [line for line in err.replace("\r", "\n").splitlines() if line.strip()]
    return lines[-1] if lines else ""


# A killed parent leaves quiet workers ------------------------------------------------------------

@pytest.mark.parametrize("when", ["start-up", "mid-run"])
def test_a_killed_generate_leaves_quiet_workers_and_resumes(tmp_path, when):
    out = tmp_path / "killed.h5"
    args = ["generate", "--config", str(TINY), "--samples", "600", "--out", str(out)]
    proc = _start(*args, "--workers", "2")
    try:  # start-up: the first worker has just started (the parent hands it the task); mid-run: results flow
        _wait_for((lambda: _spawned_workers(proc.pid)) if when == "start-up" else (lambda: len(_blocks(out)) >= 2))
        _quiet(_kill(proc))
    finally:
        _reap(proc)
    assert not out.exists()
    resumed = cli(*args, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert out.is_file() and not partial_dir(out).exists()


@pytest.mark.parametrize("when", ["start-up", "mid-run"])
def test_a_killed_navigate_leaves_quiet_workers_and_resumes(tmp_path, when):
    out = tmp_path / "nav"
    args = ["navigate", "--scenes", "3", *NAV_FAST, "--out", str(out)]
    proc = _start(*args, "--workers", "2")
    partial = out / "episodes.csv.partial"
    try:
        _wait_for((lambda: _spawned_workers(proc.pid)) if when == "start-up" else
                  (lambda: partial.is_file() and len(partial.read_text().splitlines()) >= 2))
        _quiet(_kill(proc))
    finally:
        _reap(proc)
    assert not (out / "episodes.csv").exists()
    resumed = cli(*args, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert len((out / "episodes.csv").read_text().splitlines()) == 1 + 6  # 3 scenes at 2 densities


@pytest.mark.parametrize("command", ["generate", "navigate"])
def test_a_worker_killed_alone_stops_the_run_in_one_line_and_the_rerun_finishes(tmp_path, command):
    """As the kernel's out-of-memory killer would: the run used to wait for the lost item for ever
    (multiprocessing.Pool replaced the worker and never heard back)."""
    if command == "generate":
        out = tmp_path / "lost.h5"
        args = ["generate", "--config", str(TINY), "--samples", "600", "--out", str(out)]
        progress, rerun = (lambda: len(_blocks(out)) >= 2), args
    else:
        out = tmp_path / "nav"
        args = ["navigate", "--scenes", "3", *NAV_FAST, "--out", str(out)]
        partial = out / "episodes.csv.partial"
        progress = lambda: partial.is_file() and len(partial.read_text().splitlines()) >= 2  # noqa: E731
        rerun = [*args, "--resume"]
    proc = _start(*args, "--workers", "2")
    try:
        _wait_for(progress)
        victim = _spawned_workers(proc.pid)[0]
        os.kill(victim, signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
    finally:
        _reap(proc)
    line = _last_line(err)
    assert proc.returncode == 1 and "Traceback" not in err, err[-800:]
    assert line.startswith(f"interrupted (worker process {victim} was killed by SIGKILL (out of memory?)): "), line
    assert ("finished blocks are kept" if command == "generate" else "finished episodes are kept") in line
    resumed = cli(*rerun)
    assert resumed.returncode == 0, resumed.stderr
    if command == "generate":
        assert out.is_file() and not partial_dir(out).exists()
    else:
        assert len((out / "episodes.csv").read_text().splitlines()) == 1 + 6


# A huge --samples starts and stops at once -------------------------------------------------------

@pytest.mark.parametrize("when", [1.0, 3.0, "rendering"])
def test_a_huge_sample_count_starts_at_once_and_stops_at_once(tmp_path, when):
    """100 million samples in blocks of one: the old start-up looked for each of the 100 million
    part files before rendering anything (minutes, deaf to SIGTERM), and an interrupt counted
    the kept parts by reading every one of them."""
    out = tmp_path / "huge.h5"
    started = time.monotonic()
    proc = _start("generate", "--config", str(TINY), "--samples", "100000000", "--set", "block_size=1",
                  "--out", str(out))
    try:
        if when == "rendering":
            _wait_for(lambda: len(_blocks(out)) >= 50, timeout=25)
        else:
            time.sleep(max(0.0, started + float(when) - time.monotonic()))
        proc.send_signal(signal.SIGTERM)
        sent = time.monotonic()
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        _reap(proc)
    assert proc.returncode == 143 and took < 5.0, f"exit {proc.returncode} after {took:.1f} s: {err[-600:]}"
    assert "Traceback" not in err and _last_line(err).startswith("interrupted (SIGTERM): "), err[-600:]
    assert not out.exists()


# Loader workers are quiet ------------------------------------------------------------------------

def _listeners(pid: int) -> list[str]:
    """The paths of the Unix sockets process ``pid`` listens on as multiprocessing's resource
    sharer (it hands the main process the file descriptor of each batch it sends)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            link = os.readlink(fd)
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[len("socket:["):-1])
    paths = []
    for line in Path("/proc/net/unix").read_text().splitlines()[1:]:
        fields = line.split()
        if len(fields) >= 8 and fields[6] in inodes and "listener-" in fields[7]:
            paths.append(fields[7])
    return paths


def _drop_a_request(pid: int) -> bool:
    """Open a request to a loader worker's resource sharer and drop it halfway (after its
    challenge), as a main process stopped mid-transfer does; whether one was dropped."""
    for worker in _descendants(pid):
        try:
            paths = _listeners(worker)
            if not paths:
                continue
            with socket.socket(socket.AF_UNIX) as sock:
                sock.settimeout(5)
                sock.connect(paths[0])
                if sock.recv(256):
                    return True
        except OSError:
            continue
    return False


def test_a_request_the_main_process_drops_leaves_loader_workers_quiet(tmp_path, tiny_val):
    data = tmp_path / "train.h5"
    generate(tiny_config(samples=200), data, progress=False)
    out = tmp_path / "run"
    proc = _start("train", "--config", str(TRAIN_TINY), "--data", str(data), "--val", str(tiny_val), "--out", str(out),
                  "--arch", "compact", "--epochs", "400", "--set", "memory_budget_mb=0", "--set", "num_workers=2")
    try:
        _wait_for(lambda: _drop_a_request(proc.pid), timeout=60)
        time.sleep(1.0)  # the worker has read the end of the dropped request by now
        os.killpg(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        _reap(proc)
    assert proc.returncode == 143, err[-600:]
    assert "Traceback" not in err and "Exception ignored" not in err and "EOFError" not in err, err[-1500:]
    assert _last_line(err).startswith("interrupted (SIGTERM): ")


# A training file that goes bad is named ----------------------------------------------------------

@pytest.mark.parametrize("resume", [False, True])
def test_a_training_file_truncated_mid_run_is_named(tmp_path, tiny_dataset, tiny_val, compact_runs, resume):
    """Each epoch's loader workers open the file again: once it is truncated the error names it,
    not the checkpoint (--resume) or --val file that was opened last."""
    data = tmp_path / "train.h5"
    shutil.copy(tiny_dataset, data)
    out = tmp_path / "run"
    before = 0.0
    if resume:
        compact_runs.copy("collision_free", out)
        before = (out / "last.pt").stat().st_mtime
    proc = _start("train", "--config", str(TRAIN_TINY), "--data", str(data), "--val", str(tiny_val), "--out", str(out),
                  "--arch", "compact", "--epochs", "400", "--set", "memory_budget_mb=0", "--set", "num_workers=2",
                  *(["--resume"] if resume else []))
    try:
        _wait_for(lambda: (out / "last.pt").is_file() and (out / "last.pt").stat().st_mtime > before)
        with open(data, "r+b") as fh:
            fh.truncate(data.stat().st_size // 2)
        _, err = proc.communicate(timeout=60)
    finally:
        _reap(proc)
    line = _last_line(err)
    assert proc.returncode == 2 and "Traceback" not in err, err[-1500:]
    assert line.startswith(f"error: {data} cannot be read as HDF5 (") and "truncated" in line, line
    assert "last.pt" not in line and "best.pt" not in line and str(tiny_val) not in line


def test_a_training_file_with_a_damaged_object_header_is_one_line(tmp_path, tiny_dataset, tiny_val):
    """Its superblock reads, its camera group does not: h5py's KeyError was a traceback."""
    import h5py

    data = tmp_path / "header.h5"
    shutil.copy(tiny_dataset, data)
    with h5py.File(data, "r") as f:
        header = h5py.h5o.get_info(f["camera"].id).addr
    with open(data, "r+b") as fh:
        fh.seek(header + 16)
        fh.write(b"\x5a" * 64)
    proc = cli("train", "--config", str(TRAIN_TINY), "--data", str(data), "--val", str(tiny_val),
               "--out", str(tmp_path / "run"), "--arch", "compact")
    assert_one_line_error(proc, f"{data} is damaged (")
    assert not (tmp_path / "run").exists()
