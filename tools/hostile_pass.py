"""The developer-side hostile pass: several hundred real `depthnav` processes fed bad values, bad and
damaged files, meaningless flags, settings files edited between runs, signals at random points,
SIGKILL of a parent with workers, huge runs and two runs on one output; each case's outcome is
classified and the totals are printed by category.

    .venv/bin/python tools/hostile_pass.py --work /tmp/hostile [--only CATEGORY] [--seed 0]

Outcomes: ``clean`` (what a user should see: one ``error:``/``interrupted`` line and a non-zero exit
for bad input, a finished run for good input), ``traceback``, ``hang`` (no exit within the case's
limit, or more than ``SIGNAL_GRACE_S`` after a signal), ``silent`` (meaningless input accepted
without a word), ``lost`` (an interrupted or refused run left a file that looks complete, or a
resumed run differs from an uninterrupted one, or mixed two settings), ``misleading`` (the line
does not name the input that is bad), ``noisy`` (more than one line, or orphaned workers that
printed). Not part of the test suite: it takes tens of minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter, defaultdict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "configs" / "generate_tiny.yaml"
SIGNAL_GRACE_S = 10.0
"""How long a run may take to end after SIGTERM or SIGINT, seconds."""
NAV_FAST = ["--planners", "exhaustive", "--barrels", "3", "--renderer", "raycast",
            "--set", "planner.exhaustive.angles=20", "--set", "planner.dwa.turn_rates=2"]
TIMED = ("edits", "signals", "kill_parent", "kill_worker", "huge", "concurrency")
"""Categories whose cases time signals, so run one at a time."""
GEN_FAST = ["--config", str(TINY), "--samples", "4", "--set", "block_size=2"]


@dataclass
class Result:
    rc: int | None
    out: str
    err: str
    seconds: float
    after_signal_s: float | None = None

    @property
    def lines(self) -> list[str]:
        """stderr's lines that are neither progress bars nor warnings."""
        text = self.err.replace("\r", "\n")
        return [ln for ln in text.splitlines() if ln.strip() and "%|" not in ln and "it/s]" not in ln
                and not ln.startswith("warning:")]


def run(argv: list[str], cwd: Path, timeout: float = 180.0, sig: int | None = None, at: float = 0.0,
        group: bool = False, stdin_env: dict[str, str] | None = None) -> Result:
    """Run `depthnav ARGV` in a fresh process; with ``sig``, send it after ``at`` seconds (to the
    process group with ``group``). rc None: it did not end in time (killed)."""
    env = dict(os.environ, **(stdin_env or {}))
    start = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "depthnav.launch", *argv], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    sent = None
    if sig is not None:
        try:
            proc.wait(timeout=at)
        except subprocess.TimeoutExpired:
            sent = time.monotonic()
            os.killpg(proc.pid, sig) if group else proc.send_signal(sig)
    limit = SIGNAL_GRACE_S if sent is not None else timeout
    try:
        out, err = proc.communicate(timeout=limit)
        rc: int | None = proc.returncode
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        rc = None
    end = time.monotonic()
    if cwd != ROOT:  # kept beside the case, for the cases that are not clean
        runs = len(list(cwd.glob("stderr_*.txt")))
        (cwd / f"stderr_{runs}.txt").write_text(f"argv: {argv}\nrc: {rc}\nsignal: {sig} at {at} s\n\n{err}")
    return Result(rc, out, err, end - start, None if sent is None else end - sent)


def refused(r: Result, *names: str) -> str:
    """The outcome of a run that should refuse its input in one line naming ``names``."""
    if "Traceback" in r.err or "Traceback" in r.out:
        return "traceback"
    if r.rc is None:
        return "hang"
    if r.rc == 0:
        return "silent"
    if len(r.lines) != 1:
        return "noisy"
    return "clean" if all(n.lower() in r.lines[0].lower() for n in names) else "misleading"


def warned_or_refused(r: Result, *names: str) -> str:
    """A run given a meaningless flag: refused in one line, or finished with a ``warning:`` naming it."""
    if r.rc == 0 and "Traceback" not in r.err:
        warnings = [ln for ln in r.err.splitlines() if ln.startswith("warning:")]
        if not warnings:
            return "silent"
        return "clean" if any(all(n.lower() in w.lower() for n in names) for w in warnings) else "misleading"
    return refused(r, *names)


def interrupted(r: Result, leftover: list[Path]) -> str:
    """A run sent SIGTERM/SIGINT: it ends within the grace time with one line (or had finished),
    and leaves nothing that looks complete unless it finished."""
    if "Traceback" in r.err:
        return "traceback"
    if r.rc is None:
        return "hang"
    if r.rc == 0 or (r.rc < 0 and not r.err.strip()):
        return "clean"  # finished first, or ended by the signal's default action before Python was up
    if r.rc not in (130, 143, 2) or len(r.lines) != 1:
        return "noisy"
    return "lost" if any(p.exists() for p in leftover) else "clean"


@dataclass
class Case:
    category: str
    name: str
    go: Callable[[Path], str]
    """Runs the case in its own directory; returns its outcome."""


@dataclass
class Fixtures:
    """Files every case may read: made once by the real pipeline."""

    root: Path
    train: Path = field(init=False)
    test: Path = field(init=False)
    run_dir: Path = field(init=False)
    model: Path = field(init=False)

    def __post_init__(self) -> None:
        self.train, self.test = self.root / "train.h5", self.root / "test.h5"
        self.run_dir, self.model = self.root / "run", self.root / "model.pt"

    def make(self) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        steps = [
            (self.train, ["generate", "--config", str(TINY), "--samples", "40", "--out", str(self.train)]),
            (self.test, ["generate", "--config", str(TINY), "--samples", "20", "--split", "test",
                         "--out", str(self.test)]),
            (self.run_dir / "best.pt", ["train", "--data", str(self.train), "--val", str(self.test), "--out",
                                        str(self.run_dir), "--arch", "compact", "--weights", "none",
                                        "--epochs", "1", "--batch-size", "8"]),
            (self.model, ["export", "--checkpoint", str(self.run_dir / "best.pt"), "--out", str(self.model)]),
        ]
        for target, argv in steps:
            if not target.exists():
                r = run(argv, ROOT, timeout=900)
                if r.rc != 0:
                    sys.exit(f"fixture {target} failed: {r.err[-2000:]}")


def _case_dir(work: Path, case: Case) -> Path:
    path = work / "cases" / f"{case.category}__{case.name}".replace("/", "_")
    shutil.rmtree(path, ignore_errors=True)
    path.mkdir(parents=True)
    return path


def main() -> None:
    from hostile_cases import all_cases  # the case tables live beside this file

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, required=True)
    parser.add_argument("--only", default=None, help="comma list of categories")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--jobs", type=int, default=2, help="cases run at once in the input categories (the "
                        "signal, kill, huge, edit and concurrency cases always run one at a time)")
    args = parser.parse_args()
    fx = Fixtures(args.work / "fixtures")
    fx.make()
    cases = all_cases(fx, random.Random(args.seed))
    if args.only:
        cases = [c for c in cases if c.category in args.only.split(",")]
    totals: dict[str, Counter] = defaultdict(Counter)
    bad: list[str] = []
    def judge(case: Case) -> str:
        try:
            outcome = case.go(_case_dir(args.work, case))
        except Exception as exc:  # a broken case is reported, not hidden
            outcome = f"harness:{type(exc).__name__}:{exc}"[:200]
        print(f"{case.category}/{case.name}: {outcome}", flush=True)
        return outcome

    timed = [c for c in cases if c.category in TIMED]
    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        outcomes = list(pool.map(judge, [c for c in cases if c.category not in TIMED]))
    outcomes += [judge(c) for c in timed]
    for case, outcome in zip([c for c in cases if c.category not in TIMED] + timed, outcomes):
        totals[case.category][outcome.split(":")[0]] += 1
        if outcome != "clean":
            bad.append(f"{case.category}/{case.name}: {outcome}")
    print("\ncategory               cases  clean  traceback  hang  silent  lost  misleading  noisy  harness")
    for cat, c in sorted(totals.items()):
        print(f"{cat:<22} {sum(c.values()):>5}  {c['clean']:>5}  {c['traceback']:>9}  {c['hang']:>4}  "
              f"{c['silent']:>6}  {c['lost']:>4}  {c['misleading']:>10}  {c['noisy']:>5}  {c['harness']:>7}")
    grand = sum((c for c in totals.values()), Counter())
    print(f"{'total':<22} {sum(grand.values()):>5}  {grand['clean']:>5}  {grand['traceback']:>9}  "
          f"{grand['hang']:>4}  {grand['silent']:>6}  {grand['lost']:>4}  {grand['misleading']:>10}  "
          f"{grand['noisy']:>5}  {grand['harness']:>7}")
    if bad:
        print("\nnot clean:\n" + "\n".join(bad))
    if args.json:
        args.json.write_text(json.dumps({k: dict(v) for k, v in totals.items()} | {"not_clean": bad}, indent=1))


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    main()
