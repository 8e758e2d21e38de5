"""The recording benchmark: what ``depthnav navigate --record DIR`` adds to a navigate run's wall
time, with and without it measured in the same run.

Each round runs one `depthnav navigate` command twice in fresh processes, without and with
``--record`` (which goes first alternates between rounds, so a slowly changing load falls on both
alike): the whole command as a user waits for it (start-up, warm-up drives, every episode, the
report, and with ``--record`` every episode's bag). The medians are printed side by side with
their ratio; the aim is at most 1.10. Beside them, in this process, the same episodes driven
with and without a recorder: the episodes' own wall seconds, and of the recorder's seconds how
many went to encoding the messages as the episode ran and how many to writing the bags, so a miss
can be traced to its part. The learned planner's model is a freshly initialised compact
collision-free network written as an ONNX model file (speed does not depend on the weights).

Run it as ``python -m depthnav.navigate.bench_record [--scenes N] [--barrels B] [--rounds R] [--check]``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from depthnav.bench_targets import Target, report_and_check, require_count
from depthnav.config import GenerateConfig, NavigateConfig, load_config
from depthnav.deploy.export import write_model_file
from depthnav.deploy.modelfile import embodiment_metadata
from depthnav.deploy.wrapper import DeployedModel
from depthnav.errors import DepthnavError
from depthnav.learn.checkpoint import untrained_model
from depthnav.navigate.record import RecordTarget
from depthnav.navigate.runner import EpisodeRunner
from depthnav.navigate.specs import episode_specs, n_world_episodes

PLANNERS = "exhaustive,dwa,learned_to_goal"
RATIO_LIMIT = 1.10
"""Wall time of a navigate run with --record over without (issue 24's aim)."""


@dataclass
class RecordBench:
    barrels: int
    scenes: int
    """Scenes of the forest, or start/goal pairs of a sector world."""
    rounds: int
    world: str = "forest"
    walls: dict[str, list[float]] = field(default_factory=lambda: {"without": [], "with": []})
    """Wall seconds of each round's command, without and with --record."""
    episodes: dict[str, float] = field(default_factory=dict)
    """In-process seconds: the episodes without and with a recorder, and the recorder's encoding and writing."""
    size_mb: float = 0.0
    """MiB of the bags one recorded run wrote."""
    messages: int = 0

    def median(self, key: str) -> float:
        return float(np.median(self.walls[key]))

    def targets(self) -> list[Target]:
        return [Target("navigate wall time with --record / without", self.median("with") / self.median("without"),
                       "<=", RATIO_LIMIT, "x")]


def model_file(directory: Path) -> Path:
    """A freshly initialised compact collision-free network as an ONNX model file (ONNX Runtime)."""
    torch.manual_seed(0)
    embodiment = GenerateConfig()
    wrapper = DeployedModel(untrained_model("compact", "collision_free", embodiment)).eval()
    meta = embodiment_metadata(embodiment, "collision_free", "compact")
    h, w = meta["image_size"]
    path = directory / "model.onnx"
    with torch.no_grad():
        write_model_file(wrapper, torch.full((2, h, w), 2.0), "onnx", path, json.dumps(meta))
    return path


def _world_options(b: RecordBench) -> list[str]:
    """The --set overrides of the benchmark's world (its scenes, or its pairs)."""
    if b.world == "forest":
        return [f"barrels=[{b.barrels}]", f"scenes={b.scenes}"]
    return [f"world={b.world}", f"sector.pairs={b.scenes}"]


def _command(model: Path, out: Path, b: RecordBench, record: Path | None) -> list[str]:
    command = [sys.executable, "-m", "depthnav.cli", "navigate", "--model", str(model), "--planners", PLANNERS,
               "--out", str(out), "--overwrite"]
    command += [part for option in _world_options(b) for part in ("--set", option)]
    return command + (["--record", str(record)] if record is not None else [])


def _wall(command: list[str]) -> float:
    """Wall seconds of ``command``; a failure is a one-line error."""
    start = time.perf_counter()
    proc = subprocess.run(command, stdin=subprocess.DEVNULL, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise DepthnavError(f"`depthnav navigate ...` failed ({last[:160]})")
    return wall


def _in_process(bench: RecordBench, model: Path, directory: Path) -> None:
    """The run's episodes driven in this process without and with a recorder (after a warm-up)."""
    cfg, embodiment = load_config(NavigateConfig, None, _world_options(bench)), GenerateConfig()
    plain = EpisodeRunner(cfg, embodiment, {"collision_free": model})
    recording = EpisodeRunner(cfg, embodiment, {"collision_free": model}, RecordTarget(directory / "in_process"))
    specs = episode_specs(cfg, PLANNERS.split(","), None, n_world_episodes(cfg, embodiment))
    for spec in specs:  # warm-up: every planner and knowledge mode once in both
        plain.run(spec)
        recording.run(spec)
    totals = dict.fromkeys(("without", "with", "encoding", "writing"), 0.0)
    for spec in specs:
        for key, runner in (("without", plain), ("with", recording)):
            t0 = time.perf_counter()
            runner.run(spec)
            totals[key] += time.perf_counter() - t0
        recorder = recording.last_recorder
        assert recorder is not None
        totals["encoding"] += recorder.seconds
        totals["writing"] += recorder.write_seconds
    bench.episodes = totals


def run_benchmark(barrels: int = 5, scenes: int = 3, rounds: int = 2, world: str = "forest") -> RecordBench:
    """Median wall seconds of the navigate command without and with --record over ``rounds``
    interleaved rounds, and the in-process breakdown of the same episodes; ``world`` is the
    forest (``scenes`` scenes of ``barrels`` barrels) or a sector world (``scenes`` pairs)."""
    require_count("barrels", barrels, minimum=0)
    require_count("scenes", scenes)
    require_count("rounds", rounds)
    if world not in ("forest", "sector_sparse", "sector_dense"):
        raise DepthnavError(f"--world must be forest, sector_sparse or sector_dense; got {world!r}")
    bench = RecordBench(barrels, scenes, rounds, world)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        model = model_file(root)
        for i in range(rounds):
            order = ("without", "with") if i % 2 == 0 else ("with", "without")
            for key in order:
                record = root / "bags" if key == "with" else None
                if record is not None:  # a fresh DIR each time (removing the last one is not timed)
                    shutil.rmtree(record, ignore_errors=True)
                bench.walls[key].append(_wall(_command(model, root / f"nav_{key}", bench, record)))
        bags = list((root / "bags").rglob("*.mcap"))
        bench.size_mb = sum(p.stat().st_size for p in bags) / 2**20
        _in_process(bench, model, root)
        shutil.rmtree(root / "bags", ignore_errors=True)
    return bench


def format_report(b: RecordBench) -> str:
    runs = len(b.walls["with"])
    e = b.episodes
    where = f"forest {b.barrels} barrels, {b.scenes} scenes" if b.world == "forest" else f"{b.world}, {b.scenes} pairs"
    lines = [f"navigate --record: {PLANNERS} x perception,costmap, {where}, one worker; median of {runs} fresh "
             "processes each, alternating",
             f"  {'':<26}{'without':>9}{'with':>9}{'ratio':>8}",
             f"  {'command wall s, median':<26}{b.median('without'):>9.2f}{b.median('with'):>9.2f}"
             f"{b.median('with') / b.median('without'):>8.3f}",
             f"  {'command wall s, fastest':<26}{min(b.walls['without']):>9.2f}{min(b.walls['with']):>9.2f}"
             f"{min(b.walls['with']) / min(b.walls['without']):>8.3f}",
             f"  {'episodes only, s':<26}{e['without']:>9.2f}{e['with']:>9.2f}{e['with'] / e['without']:>8.3f}",
             f"  recorder: {e['encoding']:.2f} s encoding as the episodes ran, {e['writing']:.2f} s writing the bags; "
             f"one recorded run wrote {b.size_mb:.1f} MiB",
             f"  {b.targets()[0].line()}"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--barrels", type=int, default=5, help="Barrels of the forest.")
    parser.add_argument("--scenes", type=int, default=3, help="Scenes, or a sector world's pairs (each driven by "
                        "every planner and knowledge).")
    parser.add_argument("--world", default="forest", help="forest, sector_sparse or sector_dense.")
    parser.add_argument("--rounds", type=int, default=2, help="Rounds of both commands; each reports its median.")
    parser.add_argument("--check", action="store_true", help="Exit 1 when a printed target is missed.")
    args = parser.parse_args(argv)
    try:
        result = run_benchmark(args.barrels, args.scenes, args.rounds, args.world)
    except DepthnavError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return report_and_check("record", format_report(result), result.targets(), args.check)


if __name__ == "__main__":
    sys.exit(main())
