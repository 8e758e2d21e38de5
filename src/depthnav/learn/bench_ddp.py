"""The data-parallel training benchmark: `depthnav train` on one process beside the same run under
`torchrun --nproc-per-node 2` (gloo on the CPU), both from the same run on the same machine.

Each runs the real command for the same epochs on the same file and global batch; the figures
come from the checkpoints' own records (training time of the last epoch, validation apart).
One process uses every core for its intra-op threads; under torchrun each rank gets an equal
share of them, as torchrun sets it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from depthnav.bench_targets import Target, require_arch, require_count
from depthnav.config import GenerateConfig, load_config
from depthnav.errors import DepthnavError
from depthnav.generate.stage import generate
from depthnav.learn.checkpoint import load_checkpoint

BENCH_SAMPLES = 1200
"""Training samples of the file made when none is given (plus a quarter as many held out)."""


@dataclass
class DDPBench:
    arch: str
    batch_size: int
    samples: int
    rows: dict[int, dict[str, float]] = field(default_factory=dict)
    """Processes -> samples/s and ms per global step of the last epoch."""

    def targets(self) -> list[Target]:
        """None: the issue asks for the figures, not a limit."""
        return []


def run_benchmark(data: Path | None, arch: str = "compact", batch_size: int = 256, epochs: int = 2) -> DDPBench:
    """Train ``epochs`` epochs on ``data`` (or a made file) with 1 and with 2 processes."""
    require_arch(arch)
    require_count("batch-size", batch_size, minimum=2)
    require_count("epochs", epochs)
    torchrun = shutil.which("torchrun", path=str(Path(sys.executable).parent))
    depthnav = shutil.which("depthnav", path=str(Path(sys.executable).parent))
    if torchrun is None or depthnav is None:
        raise DepthnavError("the DDP benchmark needs torchrun and depthnav beside this Python; install "
                            "'depthnav[learn]' into this environment")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        if data is None:
            data = root / "train.h5"
            generate(load_config(GenerateConfig, None, [f"samples={BENCH_SAMPLES}"]), data, workers=2, progress=False)
        val = root / "val.h5"
        generate(load_config(GenerateConfig, None, [f"samples={max(BENCH_SAMPLES // 4, 50)}", "split=test"]), val,
                 workers=2, progress=False)
        bench = DDPBench(arch, batch_size, 0)
        for procs in (1, 2):
            out = root / f"run{procs}"
            args = [depthnav, "train", "--data", str(data), "--val", str(val), "--out", str(out), "--arch", arch,
                    "--weights", "none", "--epochs", str(epochs), "--batch-size", str(batch_size)]
            if procs > 1:
                args = [torchrun, "--standalone", "--nproc-per-node", str(procs), "--no-python", *args]
            env = {**os.environ, "OMP_NUM_THREADS": str(max((os.cpu_count() or 1) // procs, 1))}
            done = subprocess.run(args, capture_output=True, text=True, env=env)
            if done.returncode != 0:
                last = (done.stderr.strip().splitlines() or ["no message"])[-1]
                raise DepthnavError(f"the {procs}-process training run failed: {last}")
            record = load_checkpoint(out / "last.pt")["metrics"]
            steps = -(-int(load_checkpoint(out / "last.pt")["dataset"]["n_samples"]) // batch_size)
            bench.samples = int(load_checkpoint(out / "last.pt")["dataset"]["n_samples"])
            bench.rows[procs] = {"samples_per_s": float(record["samples_per_s"]),
                                 "step_ms": 1000.0 * float(record["epoch_seconds"]) / steps}
    return bench


def format_report(b: DDPBench) -> str:
    one, two = b.rows[1], b.rows[2]
    return "\n".join([
        f"DDP benchmark: {b.arch}, global batch {b.batch_size}, {b.samples} samples, gloo on the CPU, last epoch",
        f"  {'processes':<12}{'samples/s':>12}{'ms per step':>14}",
        *(f"  {p:<12}{r['samples_per_s']:>12.1f}{r['step_ms']:>14.1f}" for p, r in b.rows.items()),
        f"  2 processes / 1 process: {two['samples_per_s'] / one['samples_per_s']:.2f}x the samples/s"])
