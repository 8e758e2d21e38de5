"""The navigation benchmark: trajectories checked and planning time per replanning of every planner
and knowledge mode, on a quiet machine and beside a competing CPU-bound process, in one run.

Local planning time is the wall time of the planner's own call in one replanning (model inference,
trajectory generation, collision checking and scoring; rendering, the cost map's update, the route
and the simulation apart), reported at p50 and p99; sensing (render + map update) is reported beside
it as a mean, so the two are never mixed. Each planner's episodes run
twice: alone, then with a busy process this benchmark starts (and stops) itself, so both columns
come from the same run on the same machine. Timing does not depend on the weights, so the models
are freshly initialised networks of the chosen architecture, written as model files of the chosen
runtime (default: ONNX Runtime, the fastest batch-1 path) and loaded back as navigate loads a
user's file, with navigate's default of one intra-op thread.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np
import torch

from depthnav.bench_targets import Target, require_arch, require_count
from depthnav.config import GenerateConfig, NavigateConfig
from depthnav.deploy.bench_export import RUNTIME_OPTIONS, runtime_model
from depthnav.errors import DepthnavError
from depthnav.navigate.local import PLANNERS
from depthnav.navigate.runner import EpisodeRunner
from depthnav.navigate.knowledge import KNOWLEDGE
from depthnav.navigate.specs import EpisodeSpec

LOADS = ("quiet", "loaded")
PARTS = ("inference", "generation", "checking", "fallback")
SENSING = ("render", "mapping")
# A CPU-bound loop that ends by itself once the benchmark's process is gone.
BUSY_LOOP = "import os\nparent = os.getppid()\nwhile os.getppid() == parent:\n    sum(range(100000))\n"


@dataclass
class Row:
    """One planner and knowledge mode: per-replanning figures, milliseconds unless named."""

    checked: float
    """Mean trajectories checked per replanning (fallback stages and failed replannings included)."""
    parts: dict[str, float]
    """Mean ms per replanning of each of PARTS and of sensing (SENSING summed), quiet."""
    p50: dict[str, float] = field(default_factory=dict)
    """Median local planning ms per replanning, by load."""
    p99: dict[str, float] = field(default_factory=dict)
    """99th-percentile local planning ms per replanning, by load."""


@dataclass
class NavBench:
    arch: str
    barrels: int
    scenes: int
    runtime: str = "onnx file (ORT)"
    rows: dict[tuple[str, str], Row] = field(default_factory=dict)

    def targets(self) -> list[Target]:
        """Issue 20's aims: learned to-goal plans locally in at most 1.0 ms at p50 with PiPS
        knowledge (at least 13x faster than exhaustive-200 PiPS) and at most 0.8 ms with a cost map;
        issue 11's p99 aims stay (PiPS p99 at most 10 ms, loaded p99 at most 2x quiet); each learned
        planner is faster than exhaustive search in both modes."""
        learned, exhaustive = self.rows.get(("learned_to_goal", "perception")), self.rows.get(("exhaustive", "perception"))
        if learned is None or exhaustive is None:
            return []
        out = [Target("learned to-goal PiPS local planning p50", learned.p50["quiet"], "<=", 1.0, " ms"),
               Target("learned to-goal PiPS local planning p99", learned.p99["quiet"], "<=", 10.0, " ms"),
               Target("exhaustive-200 / learned to-goal PiPS p50", exhaustive.p50["quiet"] / learned.p50["quiet"],
                      ">=", 13.0, "x", digits=1),
               Target("learned to-goal PiPS p99 loaded / quiet", learned.p99["loaded"] / learned.p99["quiet"],
                      "<=", 2.0, "x")]
        costmap = self.rows.get(("learned_to_goal", "costmap"))
        if costmap is not None:
            out.append(Target("learned to-goal cost-map local planning p50", costmap.p50["quiet"], "<=", 0.8, " ms"))
        for kind in KNOWLEDGE:
            for name in ("learned_to_goal", "learned_gaussian"):
                mine, theirs = self.rows.get((name, kind)), self.rows.get(("exhaustive", kind))
                if mine is not None and theirs is not None:
                    out.append(Target(f"exhaustive / {name} {kind} p50", theirs.p50["quiet"] / mine.p50["quiet"],
                                      ">=", 1.0, "x", digits=1))
        return out


@contextmanager
def competing_process() -> Iterator[subprocess.Popen]:
    """A CPU-bound Python process for as long as the block runs; stopped (and reaped) after."""
    busy = subprocess.Popen([sys.executable, "-c", BUSY_LOOP], stdin=subprocess.DEVNULL)
    try:
        time.sleep(0.2)  # let it reach its loop
        yield busy
    finally:
        busy.kill()
        busy.wait()


def run_benchmark(arch: str = "compact", barrels: int = 5, scenes: int = 3, runtime: str = "onnx") -> NavBench:
    """Every planner and knowledge mode over ``scenes`` scenes of ``barrels`` barrels, quiet and
    loaded, the learned planners' models run in ``runtime`` (eager, torchscript or onnx)."""
    require_arch(arch)
    require_count("barrels", barrels, minimum=0)
    require_count("scenes", scenes)
    if runtime not in RUNTIME_OPTIONS:
        raise DepthnavError(f"--runtime must be {', '.join(RUNTIME_OPTIONS)}; got {runtime!r}")
    cfg, embodiment = NavigateConfig(barrels=[barrels], scenes=scenes), GenerateConfig()
    torch.set_num_threads(cfg.threads)
    with tempfile.TemporaryDirectory() as tmp:
        models = {head: runtime_model(arch, head, RUNTIME_OPTIONS[runtime], Path(tmp), cfg.threads)
                  for head in ("collision_free", "best_angle")}
    runner = EpisodeRunner(cfg, embodiment, {})
    runner.models = models  # freshly initialised networks stand where the runner holds the user's model files
    bench = NavBench(arch, barrels, scenes, RUNTIME_OPTIONS[runtime])
    for name in PLANNERS:
        for kind in (("perception",) if name == "naive" else KNOWLEDGE):
            _episodes(cfg, runner, name, kind, 1)  # compiles and warms every kernel first
            results = {}
            for load in LOADS:
                with competing_process() if load == "loaded" else nullcontext():
                    results[load] = _episodes(cfg, runner, name, kind, scenes)
            quiet = results["quiet"]
            replans = max(sum(r.replannings for r in quiet), 1)
            row = Row(sum(r.trajectories_checked for r in quiet) / replans,
                      {k: 1000.0 * sum(r.timings[k] for r in quiet) / replans for k in PARTS})
            row.parts["sensing"] = 1000.0 * sum(r.timings[k] for r in quiet for k in SENSING) / replans
            for load in LOADS:
                times = [1000.0 * s for r in results[load] for s in r.plan_seconds]
                row.p50[load], row.p99[load] = (float(np.percentile(times, q)) for q in (50, 99))
            bench.rows[(name, "none" if name == "naive" else kind)] = row
    return bench


def _episodes(cfg: NavigateConfig, runner: EpisodeRunner, name: str, kind: str, scenes: int) -> list:
    """The results of planner ``name`` with ``kind`` knowledge over the first ``scenes`` scenes."""
    return [runner.run(EpisodeSpec(0, name, kind, "sparse", cfg.barrels[0], scene, cfg.planner.learned.k))[1]
            for scene in range(scenes)]


def format_report(b: NavBench) -> str:
    lines = [f"navigation benchmark: {b.arch} models ({b.runtime}), {b.barrels} barrels, {b.scenes} scenes; local planning ms per "
             "replanning (the planner's call), quiet and beside a busy process; sensing apart",
             f"  {'planner':<18}{'knowledge':<11}{'checked':>8}{'infer':>7}{'gen':>7}{'check':>7}{'fallbk':>7}"
             f"{'p50 quiet':>11}{'p99 quiet':>11}{'p50 loaded':>12}{'p99 loaded':>12}{'sensing':>9}"]
    for (name, kind), r in b.rows.items():
        lines.append(f"  {name:<18}{kind:<11}{r.checked:>8.1f}{r.parts['inference']:>7.2f}"
                     f"{r.parts['generation']:>7.2f}{r.parts['checking']:>7.2f}{r.parts['fallback']:>7.2f}"
                     f"{r.p50['quiet']:>11.2f}{r.p99['quiet']:>11.2f}{r.p50['loaded']:>12.2f}{r.p99['loaded']:>12.2f}"
                     f"{r.parts['sensing']:>9.2f}")
    lines.append("  infer, gen, check (fallbk: their fallback stages' share), sensing (render + map update): "
                 "mean ms per replanning, quiet; p50/p99: the planner's whole call (scoring included)")
    lines.extend(t.line() for t in b.targets())
    return "\n".join(lines)
