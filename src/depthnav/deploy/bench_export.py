"""The deployment benchmarks: batch-1 latency and batch-64 throughput on the CPU of the eager
model, the TorchScript file and the torch.export file, all measured in the same run; and
:func:`latency_table`, batch-1 latency per runtime x architecture on one thread, as navigate's
planners call the model (numpy in and out, through ``load_model``).

Speed does not depend on the weights, so the networks are freshly initialised (no training run
or dataset needed); the files are written, then loaded back as a user would.
"""

from __future__ import annotations

import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from depthnav.bench_targets import Target, require_arch, require_count
from depthnav.config import GenerateConfig
from depthnav.deploy.export import file_model, importable
from depthnav.deploy.modelfile import LoadedModel, embodiment_metadata, in_memory_model
from depthnav.deploy.wrapper import DeployedModel
from depthnav.errors import DepthnavError
from depthnav.learn.checkpoint import untrained_model
from depthnav.learn.timing import median_seconds


@dataclass
class ExportBench:
    arch: str
    threads: int
    rows: dict[str, tuple[float, float]] = field(default_factory=dict)
    """Variant -> (batch-1 latency ms, batch-64 images/s)."""

    def targets(self) -> list[Target]:
        """Neither exported file is slower at batch 1 than the eager model it came from."""
        eager = self.rows["eager"][0]
        worst = max(lat / eager for lat, _ in self.rows.values())
        return [Target("slowest file latency / eager", worst, "<=", 1.00)]


def run_benchmark(arch: str = "alexnet", repeats: int = 30, batch: int = 64) -> ExportBench:
    """Batch-1 median latency over ``repeats`` calls and batch-``batch`` throughput per variant."""
    require_arch(arch)
    require_count("repeats", repeats)
    torch.manual_seed(0)
    embodiment = GenerateConfig()
    h, w = embodiment.camera.height, embodiment.camera.width
    wrapper = DeployedModel(untrained_model(arch, "collision_free", embodiment)).eval()
    one = torch.rand(1, h, w) * 4.6 + 0.4
    many = torch.rand(batch, h, w) * 4.6 + 0.4
    variants: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {"eager": wrapper}
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ts_path, ep_path = Path(tmp) / "m.pt", Path(tmp) / "m.pt2"
        torch.jit.save(torch.jit.script(wrapper), str(ts_path))
        variants["torchscript file"] = torch.jit.load(str(ts_path))
        from torch.export import Dim

        program = torch.export.export(wrapper, (many,), dynamic_shapes={"depth": {0: Dim("batch", min=1, max=65536)}})
        torch.export.save(program, str(ep_path))
        variants["torch.export file"] = torch.export.load(str(ep_path)).module()
        result = ExportBench(arch, torch.get_num_threads())
        for name, fn in variants.items():
            latency = median_seconds(fn, one, repeats) * 1000.0
            throughput = batch / median_seconds(fn, many, max(3, repeats // 10))
            result.rows[name] = (latency, throughput)
    return result


def format_report(b: ExportBench) -> str:
    lines = [f"export benchmark: {b.arch}, CPU, {b.threads} threads",
             f"  {'variant':<20}{'batch-1 ms':>12}{'batch-64 img/s':>16}"]
    for name, (lat, thr) in b.rows.items():
        lines.append(f"  {name:<20}{lat:>12.2f}{thr:>16.1f}")
    lines += [f"  {t.line()}" for t in b.targets()]
    return "\n".join(lines)


@dataclass
class LatencyTable:
    """Batch-1 latency of each runtime x architecture, measured in one run, interleaved."""

    threads: int
    calls: int
    rows: dict[tuple[str, str], tuple[float, float]] = field(default_factory=dict)
    """(runtime, arch) -> (median ms, 90th percentile ms) of ``calls`` calls."""

    def targets(self) -> list[Target]:
        """The fastest runtime of each architecture within 0.5 ms a call at the median."""
        archs = sorted({arch for _, arch in self.rows})
        return [Target(f"{arch} fastest batch-1 ms", min(p50 for (_, a), (p50, _) in self.rows.items() if a == arch),
                       "<=", 0.5, " ms") for arch in archs]


RUNTIMES = {"eager": None, "torchscript file": "torchscript", "onnx file (ORT)": "onnx"}
"""Runtime name -> export format of the file it loads (None: the in-memory torch module)."""
RUNTIME_OPTIONS = {fmt or "eager": runtime for runtime, fmt in RUNTIMES.items()}
"""``--runtime`` values (eager, torchscript, onnx) -> the runtime's name in :data:`RUNTIMES`."""


def runtime_model(arch: str, head: str, runtime: str, directory: Path, threads: int | None) -> LoadedModel:
    """A freshly initialised ``arch`` network with ``head`` as navigate would call it in
    ``runtime`` (a key of :data:`RUNTIMES`): in memory, or written to ``directory`` and loaded
    back with ``threads`` intra-op threads; warmed up."""
    torch.manual_seed(0)
    embodiment = GenerateConfig()
    wrapper = DeployedModel(untrained_model(arch, head, embodiment)).eval()
    meta = embodiment_metadata(embodiment, head, arch)
    fmt = RUNTIMES[runtime]
    if fmt is not None:
        return file_model(wrapper, meta, fmt, directory, threads)
    model = in_memory_model(wrapper, meta)
    model.warm_up()
    return model


def latency_table(archs: tuple[str, ...] = ("compact", "compact_small"), calls: int = 2000,
                  threads: int = 1, rounds: int = 10) -> LatencyTable:
    """Batch-1 latency per runtime and architecture of freshly initialised collision-free models,
    as navigate waits for it: ``LoadedModel.run`` on a (1, H, W) float32 numpy image with NaN,
    numpy out; the files are written, then loaded with ``load_model(path, threads)``. The
    variants take turns in ``rounds`` rounds (a busy machine slows them alike) after a warm-up.
    ONNX Runtime is left out when it is not installed."""
    require_count("calls", calls)
    require_count("threads", threads)
    if not archs or len(set(archs)) != len(archs):
        raise DepthnavError(f"--archs must name each architecture once, e.g. compact,compact_small; got "
                            f"{','.join(archs) or 'none'}")
    for arch in archs:
        require_arch(arch)
    previous = torch.get_num_threads()
    camera = GenerateConfig().camera
    h, w = camera.height, camera.width
    rng = np.random.default_rng(0)
    image = rng.uniform(0.4, 5.0, (1, h, w)).astype(np.float32)
    image[rng.random(image.shape) < 0.1] = np.nan
    runtimes = [r for r, fmt in RUNTIMES.items() if fmt != "onnx" or importable("onnxruntime")]
    with tempfile.TemporaryDirectory() as tmp:
        variants = {(runtime, arch): runtime_model(arch, "collision_free", runtime, Path(tmp), threads).run
                    for arch in archs for runtime in runtimes}
        torch.set_num_threads(threads)
        try:
            times = _interleaved(variants, image, calls, rounds)
        finally:
            torch.set_num_threads(previous)
    rows = {key: (float(np.percentile(t, 50)) * 1e3, float(np.percentile(t, 90)) * 1e3) for key, t in times.items()}
    return LatencyTable(threads, calls, rows)


def _interleaved(variants: dict[tuple[str, str], Callable[[np.ndarray], np.ndarray]], image: np.ndarray,
                 calls: int, rounds: int) -> dict[tuple[str, str], list[float]]:
    """Per variant, the seconds of each of ``calls`` calls, taken in turns of calls / rounds."""
    times: dict[tuple[str, str], list[float]] = {key: [] for key in variants}
    for fn in variants.values():
        for _ in range(20):
            fn(image)
    per_round = -(-calls // rounds)
    while any(len(t) < calls for t in times.values()):
        for key, fn in variants.items():
            for _ in range(min(per_round, calls - len(times[key]))):
                t0 = time.perf_counter()
                fn(image)
                times[key].append(time.perf_counter() - t0)
    return times


def format_latency_table(t: LatencyTable) -> str:
    """The table: one row per runtime and architecture, median and 90th percentile ms."""
    lines = [f"batch-1 latency, CPU, {t.threads} thread(s), {t.calls} calls each (numpy in, numpy out)",
             f"  {'runtime':<20}{'arch':<16}{'p50 ms':>9}{'p90 ms':>9}"]
    for (runtime, arch), (p50, p90) in t.rows.items():
        lines.append(f"  {runtime:<20}{arch:<16}{p50:>9.3f}{p90:>9.3f}")
    lines += [f"  {target.line()}" for target in t.targets()]
    return "\n".join(lines)
