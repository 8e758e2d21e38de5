"""`predict`'s start-up benchmark: the CPU seconds a user waits for before the first frame.

Each row runs a fresh process and reads its CPU time (user + system, from the operating system's
accounting of the child) and wall time: `depthnav predict FRAME.npy --model M` for a TorchScript
and an ONNX model file (the whole command: start-up, one model call on a 140x120 frame and the
report, so an upper bound of the start-up), beside what the runtime alone costs, measured in the
same run (``python -c pass``, ``import torch``, ``import onnxruntime``). The rows take turns in
``repeats`` rounds and each reports its median. The models are freshly initialised compact
collision-free networks written as model files (speed does not depend on the weights).

Run it as ``python -m depthnav.deploy.bench_predict [--repeats N] [--check]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from depthnav.bench_targets import Target, report_and_check, require_count
from depthnav.config import GenerateConfig
from depthnav.deploy.export import importable, write_model_file
from depthnav.deploy.modelfile import embodiment_metadata
from depthnav.deploy.wrapper import DeployedModel
from depthnav.errors import DepthnavError
from depthnav.learn.checkpoint import untrained_model

STARTUP_LIMIT = 1.5
"""CPU seconds a one-frame predict may take before its first frame (issue 23)."""
SUFFIXES = {"torchscript": ".pt", "onnx": ".onnx"}


@dataclass
class StartupBench:
    repeats: int
    rows: dict[str, tuple[float, float]] = field(default_factory=dict)
    """Row name -> (median CPU seconds, median wall seconds) of a fresh process."""

    def targets(self) -> list[Target]:
        """The ONNX model's whole one-frame command within the start-up limit (a TorchScript model
        cannot be: importing torch alone takes more, see its row)."""
        row = self.rows.get("predict, onnx model")
        return [] if row is None else [Target("predict, onnx model: CPU s", row[0], "<=", STARTUP_LIMIT, " s")]


def child_seconds(command: list[str]) -> tuple[float, float]:
    """(CPU seconds, wall seconds) of running ``command`` to the end; a failure is a one-line error."""
    with tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            err.seek(0)
            last = (err.read().decode(errors="replace").strip().splitlines() or ["no output"])[-1]
            raise DepthnavError(f"`{' '.join(command[:4])} ...` failed ({last[:160]})")
    return usage.ru_utime + usage.ru_stime, wall


def _model_files(directory: Path, formats: tuple[str, ...]) -> dict[str, Path]:
    torch.manual_seed(0)
    embodiment = GenerateConfig()
    wrapper = DeployedModel(untrained_model("compact", "collision_free", embodiment)).eval()
    meta = embodiment_metadata(embodiment, "collision_free", "compact")
    h, w = meta["image_size"]
    files = {}
    for fmt in formats:
        path = directory / f"model{SUFFIXES[fmt]}"
        with torch.no_grad():
            write_model_file(wrapper, torch.full((2, h, w), 2.0), fmt, path, json.dumps(meta))
        files[fmt] = path
    return files


def run_benchmark(repeats: int = 5, formats: tuple[str, ...] = ("torchscript", "onnx")) -> StartupBench:
    """Median CPU and wall seconds of each row over ``repeats`` interleaved rounds."""
    require_count("repeats", repeats)
    formats = tuple(f for f in formats if f != "onnx" or importable("onnxruntime"))
    python = sys.executable
    result = StartupBench(repeats)
    with tempfile.TemporaryDirectory() as tmp:
        files = _model_files(Path(tmp), formats)
        frame = Path(tmp) / "frame.npy"
        camera = GenerateConfig().camera
        np.save(frame, np.random.default_rng(0).uniform(0.5, 4.5, (camera.height, camera.width)).astype(np.float32))
        commands = {"python -c pass": [python, "-c", "pass"]}
        if "torchscript" in files:
            commands["python -c 'import torch'"] = [python, "-c", "import torch"]
        if "onnx" in files:
            commands["python -c 'import onnxruntime'"] = [python, "-c", "import onnxruntime"]
        for fmt, path in files.items():
            commands[f"predict, {fmt} model"] = [python, "-m", "depthnav.cli", "predict", str(frame), "--model",
                                                 str(path)]
        times: dict[str, list[tuple[float, float]]] = {name: [] for name in commands}
        for _ in range(repeats):
            for name, command in commands.items():
                times[name].append(child_seconds(command))
    for name, pairs in times.items():
        cpu, wall = np.median(np.asarray(pairs), axis=0)
        result.rows[name] = (float(cpu), float(wall))
    return result


def format_report(b: StartupBench) -> str:
    lines = [f"predict start-up: a fresh process each, median of {b.repeats} (CPU = user + system)",
             f"  {'command':<34}{'CPU s':>8}{'wall s':>8}"]
    lines += [f"  {name:<34}{cpu:>8.2f}{wall:>8.2f}" for name, (cpu, wall) in b.rows.items()]
    lines += [f"  {t.line()}" for t in b.targets()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="Rounds; each row reports its median.")
    parser.add_argument("--check", action="store_true", help="Exit 1 when a printed target is missed.")
    args = parser.parse_args(argv)
    result = run_benchmark(args.repeats)
    return report_and_check("predict", format_report(result), result.targets(), args.check)


if __name__ == "__main__":
    sys.exit(main())
