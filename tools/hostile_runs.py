"""The process-level cases of tools/hostile_pass.py: settings files edited between runs, signals at
random points (then --resume, compared with an uninterrupted run), SIGKILL of a parent with
workers or of one worker, huge runs and two runs on one output."""

from __future__ import annotations

import csv
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

from hostile_pass import NAV_FAST, ROOT, TINY, Case, Fixtures, Result, interrupted, refused, run

GEN_LONG = ["generate", "--config", str(TINY), "--samples", "800", "--set", "block_size=4"]
GEN_SLOW = ["generate", "--config", str(TINY), "--samples", "4000", "--set", "block_size=4"]
"""Long enough that a second run started 4 s later meets the first still running."""
NAV_LONG = ["navigate", "--scenes", "4", *NAV_FAST]
TRAIN_LONG = ["--arch", "compact", "--weights", "none", "--epochs", "3", "--batch-size", "8"]
TIMING = ("_ms_", "warmup_s", "_ms_per_replanning", "inference_threads")


def _arrays(path: Path) -> dict[str, np.ndarray]:
    import h5py

    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return {k: v for k, v in out.items() if not k.startswith("timings")}


def same_dataset(a: Path, b: Path) -> bool:
    """The two files hold the same arrays (NaN equal to NaN), timings aside."""
    x, y = _arrays(a), _arrays(b)
    return sorted(x) == sorted(y) and all(
        np.array_equal(x[k], y[k], equal_nan=x[k].dtype.kind == "f") for k in x)


def same_rows(a: Path, b: Path) -> bool:
    """The two episode tables agree in every column but the wall times."""
    def rows(p: Path) -> list[dict[str, str]]:
        with open(p, newline="") as fh:
            return [{k: v for k, v in r.items() if not any(t in k for t in TIMING)} for r in csv.DictReader(fh)]
    return rows(a) == rows(b)


class References:
    """Uninterrupted runs the resumed ones are compared with, made when first asked for."""

    def __init__(self, fx: Fixtures) -> None:
        self.root = fx.root
        self.fx = fx

    def get(self, name: str, argv: list[str], target: str) -> Path:
        out = self.root / name
        if not (out / target).exists() if target else not out.exists():
            r = run([*argv, "--out", str(out)], ROOT, timeout=900)
            if r.rc != 0:
                raise RuntimeError(f"reference {name} failed: {r.err[-500:]}")
        return out / target if target else out

    def generate(self, workers: int = 1) -> Path:
        return self.get("ref_gen.h5", GEN_LONG, "")

    def navigate(self) -> Path:
        return self.get("ref_nav", NAV_LONG, "episodes.csv")

    def other_data(self, split: str) -> Path:
        samples = "40" if split == "train" else "20"
        return self.get(f"other_{split}.h5", ["generate", "--config", str(TINY), "--samples", samples, "--split", split,
                                              "--set", "scene.n_cans=4"], "")


def _resumed(argv: list[str], d: Path, check: Callable[[], bool], plain: bool = False) -> str:
    """Rerun an interrupted command as its line says (with --resume, or as it was with
    ``plain``): it must finish and match the reference."""
    r = run(argv if plain else [*argv, "--resume"], d, timeout=600)
    if "Traceback" in r.err:
        return "traceback"
    if r.rc is None:
        return "hang"
    if r.rc != 0:
        return "lost"  # an interrupted run that cannot be finished lost its work
    return "clean" if check() else "lost"


def signal_cases(fx: Fixtures, refs: References, rng: random.Random) -> list[Case]:
    """SIGTERM or SIGINT at a random point, to the process or its group; then --resume."""
    cases = []
    plans = ([("generate", 1)] * 6 + [("generate", 2)] * 5 + [("navigate", 1)] * 5 + [("navigate", 2)] * 4
             + [("train", 1)] * 5 + [("export", 1)] * 3 + [("evaluate", 1)] * 2 + [("predict", 1)] * 2
             + [("inspect", 1)] * 2)
    for i, (command, workers) in enumerate(plans):
        sig = rng.choice([signal.SIGTERM, signal.SIGINT])
        at = rng.uniform(0.2, 9.0)
        group = rng.random() < 0.5
        name = f"{command}_w{workers}_{signal.Signals(sig).name}_{at:.1f}s{'_group' if group else ''}_{i}"

        def go(d: Path, command: str = command, workers: int = workers, sig: int = sig, at: float = at,
               group: bool = group) -> str:
            w = ["--workers", str(workers)] if workers > 1 else []
            if command == "generate":
                argv = [*GEN_LONG, *w, "--out", str(d / "o.h5")]
                r = run(argv, d, sig=sig, at=at, group=group)
                first = interrupted(r, [] if r.rc == 0 else [d / "o.h5"])
                if first != "clean" or r.rc == 0:
                    return first
                return _resumed(argv, d, lambda: same_dataset(d / "o.h5", refs.generate()), plain=True)
            if command == "navigate":
                argv = [*NAV_LONG, *w, "--out", str(d / "nav")]
                r = run(argv, d, sig=sig, at=at, group=group)
                first = interrupted(r, [] if r.rc == 0 else [d / "nav" / "episodes.csv"])
                if first != "clean" or r.rc == 0 or not (d / "nav" / "episodes.csv.partial").exists():
                    return first
                return _resumed(argv, d, lambda: same_rows(d / "nav" / "episodes.csv", refs.navigate()))
            if command == "train":
                argv = ["train", "--data", str(fx.train), "--val", str(fx.test), *TRAIN_LONG, "--out", str(d / "run")]
                r = run(argv, d, sig=sig, at=at * 2, group=group)
                first = interrupted(r, [])
                if first != "clean" or r.rc == 0 or not (d / "run" / "last.pt").exists():
                    return first
                if "epochs had finished" in r.err:  # the line says the run is complete: nothing to resume
                    return "clean" if (d / "run" / "best.pt").exists() else "misleading"
                return _resumed(argv, d, lambda: (d / "run" / "best.pt").exists())
            argv = {"export": ["export", "--checkpoint", str(fx.run_dir / "best.pt"), "--out", str(d / "m.pt")],
                    "evaluate": ["evaluate", "--checkpoint", str(fx.run_dir / "best.pt"), "--data", str(fx.test)],
                    "predict": ["predict", f"{fx.test}:0", "--model", str(fx.model)],
                    "inspect": ["inspect", str(fx.train), "--png", str(d / "a.png")]}[command]
            r = run(argv, d, sig=sig, at=at / 2, group=group)
            return interrupted(r, [] if r.rc == 0 else [d / "m.pt", d / "a.png"])
        cases.append(Case("signals", name, go))
    return cases


def _stderr_within(proc: subprocess.Popen, seconds: float) -> str | None:
    """What ``proc`` wrote to stderr once it ended, or None when it did not end within
    ``seconds`` (a hang: its whole group is then killed)."""
    try:
        return proc.communicate(timeout=seconds)[1]
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        return None


def kill_cases(fx: Fixtures, refs: References, rng: random.Random) -> list[Case]:
    """SIGKILL of a parent with 2 workers: the orphans exit within seconds without a word, and the
    rerun resumes to the uninterrupted result."""
    cases = []
    for i in range(10):
        command = "generate" if i % 2 == 0 else "navigate"
        at = rng.uniform(3.0, 9.0)

        def go(d: Path, command: str = command, at: float = at) -> str:
            argv = ([*GEN_LONG, "--workers", "2", "--out", str(d / "o.h5")] if command == "generate"
                    else [*NAV_LONG, "--workers", "2", "--out", str(d / "nav")])
            proc = subprocess.Popen([sys.executable, "-m", "depthnav.launch", *argv], cwd=d, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True, start_new_session=True)
            time.sleep(at)
            if proc.poll() is not None:
                return "clean"  # finished first: nothing to judge
            os.kill(proc.pid, signal.SIGKILL)
            err = _stderr_within(proc, 10)  # EOF only once every worker holding the pipes is gone
            if err is None:
                return "hang"
            tail = err.replace("\r", "\n")
            if "Traceback" in tail or "Error" in tail:
                return "noisy"
            check = ((lambda: same_dataset(d / "o.h5", refs.generate())) if command == "generate"
                     else (lambda: same_rows(d / "nav" / "episodes.csv", refs.navigate())))
            if command == "navigate" and not (d / "nav" / "episodes.csv.partial").exists():
                return "clean"
            return _resumed(argv, d, check)
        cases.append(Case("kill_parent", f"{command}_{at:.1f}s_{i}", go))
    return cases


def _workers(pid: int) -> list[int]:
    """The spawned worker processes of ``pid`` (Linux: /proc)."""
    found = []
    for children in Path(f"/proc/{pid}/task").glob("*/children"):
        try:
            kids = [int(k) for k in children.read_text().split()]
        except OSError:
            continue
        for kid in kids:
            try:
                if b"spawn_main" in Path(f"/proc/{kid}/cmdline").read_bytes():
                    found.append(kid)
            except OSError:
                continue
    return sorted(found)


def worker_kill_cases(fx: Fixtures, refs: References, rng: random.Random) -> list[Case]:
    """A worker killed alone (SIGKILL as the out-of-memory killer does, or SIGTERM, SIGSEGV) at a
    random point of a run with 2 workers: the run ends within seconds with one line naming the
    worker (or finished first), and the rerun finishes to the uninterrupted result."""
    cases = []
    for i in range(10):
        command = "generate" if i % 2 == 0 else "navigate"
        at = rng.uniform(2.0, 8.0)
        sig = rng.choice([signal.SIGKILL, signal.SIGKILL, signal.SIGTERM, signal.SIGSEGV])

        def go(d: Path, command: str = command, at: float = at, sig: int = sig) -> str:
            argv = ([*GEN_LONG, "--workers", "2", "--out", str(d / "o.h5")] if command == "generate"
                    else [*NAV_LONG, "--workers", "2", "--out", str(d / "nav")])
            proc = subprocess.Popen([sys.executable, "-m", "depthnav.launch", *argv], cwd=d, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True, start_new_session=True)
            time.sleep(at)
            victims = _workers(proc.pid)
            if proc.poll() is not None or not victims:
                proc.communicate()
                return "clean" if proc.returncode == 0 else "noisy"  # finished (or never started workers)
            os.kill(rng.choice(victims), sig)
            err = _stderr_within(proc, 10)
            if err is None:
                return "hang"
            lines = [x for x in err.replace("\r", "\n").splitlines() if x.strip() and "%|" not in x]
            if "Traceback" in err:
                return "traceback"
            if proc.returncode == 0:
                return "clean"  # the worker had just finished its last item
            if proc.returncode != 1 or len(lines) != 1 or not lines[0].startswith("interrupted (worker process "):
                return "noisy"
            check = ((lambda: same_dataset(d / "o.h5", refs.generate())) if command == "generate"
                     else (lambda: same_rows(d / "nav" / "episodes.csv", refs.navigate())))
            return _resumed(argv, d, check, plain=command == "generate")
        cases.append(Case("kill_worker", f"{command}_{signal.Signals(sig).name}_{at:.1f}s_{i}", go))
    return cases


def huge_cases(fx: Fixtures) -> list[Case]:
    """Huge runs start producing at once and stop within seconds of a signal."""
    def generate(d: Path, at: float, *extra: str) -> str:
        out = d / "o.h5"
        proc = subprocess.Popen([sys.executable, "-m", "depthnav.launch", "generate", "--config", str(TINY), "--samples",
                                 "100000000", "--out", str(out), *extra], cwd=d, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
        first_block = out.with_name(out.name + ".partial") / "block_000000.npz"
        deadline = time.monotonic() + (60 if extra else 20)  # a local cluster starts in seconds
        while not first_block.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
        started = first_block.exists() or proc.poll() is not None
        time.sleep(at)
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        err = _stderr_within(proc, 10)
        if err is None:
            return "hang"
        (d / "stderr_0.txt").write_text(f"rc: {proc.returncode}\nsignal: SIGTERM {at} s after block 0\n\n{err}")
        r = Result(proc.returncode, "", err, 0.0, time.monotonic() - sent)
        judged = interrupted(r, [out]) if proc.returncode != 2 else refused(r, "--samples")
        return judged if started else "hang"

    def signalled(argv: list[str], at: float) -> Callable[[Path], str]:
        return lambda d: interrupted(run([*argv, "--out", str(d / "o")], d, sig=signal.SIGTERM, at=at), [])

    return [
        Case("huge", "generate_1e8_term_0s", lambda d: generate(d, 0.0)),
        Case("huge", "generate_1e8_term_2s", lambda d: generate(d, 2.0)),
        Case("huge", "generate_1e8_dask_term_2s",
             lambda d: generate(d, 2.0, "--set", "block_size=1", "--dask", "local:1")),
        Case("huge", "generate_1e8_term_startup", lambda d: interrupted(run(
            ["generate", "--config", str(TINY), "--samples", "100000000", "--out", str(d / "o.h5")], d,
            sig=signal.SIGTERM, at=1.5), [d / "o.h5"])),
        Case("huge", "navigate_100000_scenes", signalled([*NAV_LONG[:1], "--scenes", "100000", *NAV_FAST], 6.0)),
        Case("huge", "train_1e6_epochs", signalled(["train", "--data", str(fx.train), "--val", str(fx.test), "--arch",
                                                    "compact", "--weights", "none", "--epochs", "1000000"], 8.0)),
        Case("huge", "navigate_100000_scenes_startup", signalled([*NAV_LONG[:1], "--scenes", "100000", *NAV_FAST],
                                                                 1.0)),
    ]


def concurrency_cases(fx: Fixtures) -> list[Case]:
    """Two runs on one output: the second is refused naming the first; the first finishes."""
    def pair(argv: Callable[[Path], list[str]], target: str) -> Callable[[Path], str]:
        def go(d: Path) -> str:
            first = subprocess.Popen([sys.executable, "-m", "depthnav.launch", *argv(d)], cwd=d, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, start_new_session=True)
            time.sleep(4.0)
            if first.poll() is not None:
                first.communicate()
                return "harness:the first run finished before the second started"
            second = run(argv(d), d)
            out, err = first.communicate(timeout=600)
            if first.returncode != 0 or "Traceback" in err:
                return "lost"
            if second.rc == 0:
                return "lost" if not (d / target).exists() else "silent"
            return refused(second, "another")
        return go

    return [
        Case("concurrency", "generate_twice", pair(lambda d: [*GEN_SLOW, "--out", str(d / "o.h5")], "o.h5")),
        Case("concurrency", "generate_twice_overwrite",
             pair(lambda d: [*GEN_SLOW, "--out", str(d / "o.h5"), "--overwrite"], "o.h5")),
        Case("concurrency", "navigate_twice", pair(lambda d: [*NAV_LONG, "--out", str(d / "nav")],
                                                   "nav/episodes.csv")),
        Case("concurrency", "train_twice", pair(lambda d: ["train", "--data", str(fx.train), "--val", str(fx.test),
                                                           *TRAIN_LONG, "--out", str(d / "run")], "run/best.pt")),
        Case("concurrency", "export_twice", pair(lambda d: ["export", "--checkpoint", str(fx.run_dir / "best.pt"),
                                                            "--out", str(d / "m.pt")], "m.pt")),
    ]


def edit_cases(fx: Fixtures, refs: References, rng: random.Random) -> list[Case]:
    """A settings file edited between an interrupted run and its rerun: regenerated or refused
    naming the file, never mixed."""
    cases = []

    def generate_noise(d: Path, at: float, workers: int, explicit: bool) -> str:
        noise = d / "sensor.yaml"
        noise.write_text("preset: kinect\n")
        argv = [*GEN_LONG, "--noise", str(noise), "--out", str(d / "o.h5"), "--workers", str(workers)]
        r = run(argv, d, sig=signal.SIGTERM, at=at)
        if r.rc == 0:
            return "clean"
        noise.write_text("preset: kinect_heavy\n")
        r2 = run([*argv, "--resume"] if explicit else argv, d, timeout=600)
        if r2.rc == 0:
            fresh = run([*argv[:-4], "--out", str(d / "fresh.h5")], d, timeout=600)
            return "clean" if fresh.rc == 0 and same_dataset(d / "o.h5", d / "fresh.h5") else "lost"
        return refused(r2, "sensor.yaml")

    def generate_config(d: Path, at: float) -> str:
        config = d / "gen.yaml"
        config.write_text(TINY.read_text())
        argv = ["generate", "--config", str(config), "--samples", "800", "--set", "block_size=4", "--out", str(d / "o.h5")]
        r = run(argv, d, sig=signal.SIGTERM, at=at)
        if r.rc == 0:
            return "clean"
        config.write_text(TINY.read_text().replace("seed: 0", "seed: 5"))
        r2 = run(argv, d, timeout=600)
        return "lost" if r2.rc == 0 and same_dataset(d / "o.h5", refs.generate()) else (
            "clean" if r2.rc == 0 else refused(r2, "config"))

    def navigate_file(d: Path, at: float, which: str) -> str:
        noise, world = d / "sensor.yaml", d / "world.yaml"
        noise.write_text("preset: kinect\n")
        from hostile_cases import WORLD
        world.write_text(WORLD.replace("episodes:\n", "episodes:\n" + "  - {start: [1, 2, 0], goal: [7, 4]}\n" * 5))
        extra = (["--sensor-noise", str(noise), "--scenes", "6", "--barrels", "3"] if which == "noise"
                 else ["--world", str(world)])
        argv = ["navigate", "--planners", "exhaustive", "--renderer", "raycast", "--set", "planner.exhaustive.angles=20",
                *extra, "--out", str(d / "nav")]
        r = run(argv, d, sig=signal.SIGTERM, at=at)
        if r.rc == 0 or not (d / "nav" / "episodes.csv.partial").exists():
            return "clean"
        if which == "noise":
            noise.write_text("preset: kinect_heavy\n")
        else:
            world.write_text(world.read_text().replace("x: 2.5, y: 4.5", "x: 3.0, y: 4.5"))
        return refused(run([*argv, "--resume"], d, timeout=600), f"{which if which == 'world' else 'sensor'}")

    def train_edit(d: Path, which: str) -> str:
        run_dir = d / "run"
        augment = d / "aug.yaml"
        augment.write_text("preset: kinect\n")
        base = ["train", "--val", str(fx.test), "--arch", "compact", "--weights", "none", "--batch-size", "8",
                "--out", str(run_dir)]
        aug = ["--augment", str(augment)] if which == "augment" else []
        r = run([*base, "--data", str(fx.train), *aug, "--epochs", "1"], d, timeout=600)
        if r.rc != 0:
            return "harness:first-train-failed"
        if which == "augment":
            augment.write_text("preset: kinect_heavy\n")
            return refused(run([*base, "--data", str(fx.train), *aug, "--epochs", "2", "--resume"], d), "aug.yaml")
        if which == "data":
            return refused(run([*base, "--data", str(refs.other_data("train")), "--epochs", "2", "--resume"], d),
                           "other_train.h5")
        base[base.index("--val") + 1] = str(refs.other_data("test"))
        return refused(run([*base, "--data", str(fx.train), "--epochs", "2", "--resume"], d), "--val")

    for i in range(4):
        at = rng.uniform(3.0, 8.0)
        cases.append(Case("edits", f"generate_noise_{at:.1f}s_{i}", lambda d, at=at, i=i: generate_noise(d, at, 1 + i % 2,
                                                                                                       i >= 2)))
    for i in range(3):
        at = rng.uniform(3.0, 8.0)
        cases.append(Case("edits", f"generate_config_{at:.1f}s_{i}", lambda d, at=at: generate_config(d, at)))
    for i in range(6):
        at = rng.uniform(6.0, 12.0)
        which = "noise" if i % 2 == 0 else "world"
        cases.append(Case("edits", f"navigate_{which}_{at:.1f}s_{i}", lambda d, at=at, w=which: navigate_file(d, at, w)))
    for which in ("augment", "data", "val"):
        cases.append(Case("edits", f"train_{which}", lambda d, w=which: train_edit(d, w)))
    return cases
