"""The dask generation benchmark: `generate` on a running dask cluster of 2 local worker
processes beside the built-in pool of 2 workers, same config, same run, alternating rounds.

The cluster is started once before the timed runs (as a user's scheduler would be running), so
both engines are timed from the command's start to the finished file. Also reported, for
estimating larger runs: the worker seconds per block and the bytes per sample of the part files
and of the finished file.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from depthnav.bench_targets import Target, require_count
from depthnav.config import GenerateConfig, load_config
from depthnav.errors import DepthnavError
from depthnav.generate.partial import PartialRun, partial_dir
from depthnav.generate.stage import SampleGenerator, generate


@dataclass
class DaskBench:
    samples: int
    block_size: int
    rates: dict[str, list[float]] = field(default_factory=dict)
    """Engine -> samples/s of each round."""
    block_seconds: float = 0.0
    """Worker seconds per block (all stages), from the dask runs."""
    file_bytes_per_sample: float = 0.0
    part_bytes_per_sample: float = 0.0

    def rate(self, engine: str) -> float:
        return statistics.median(self.rates[engine])

    def targets(self) -> list[Target]:
        return [Target("dask (2 local workers) / process pool (2 workers)", self.rate("dask") / self.rate("pool"),
                       ">=", 0.90)]


def run_benchmark(samples: int = 2000, rounds: int = 2) -> DaskBench:
    require_count("samples", samples)
    require_count("rounds", rounds)
    try:
        from dask.distributed import LocalCluster
    except ImportError:
        raise DepthnavError("the dask benchmark needs dask.distributed: pip install 'depthnav[cluster]'") from None
    cfg = load_config(GenerateConfig, None, [f"samples={samples}"])
    bench = DaskBench(samples, cfg.block_size, {"pool": [], "dask": []})
    with tempfile.TemporaryDirectory() as tmp, LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                                             dashboard_address=None) as cluster:
        generate(load_config(GenerateConfig, None, ["samples=100"]), Path(tmp) / "warm.h5", progress=False,
                 dask=cluster.scheduler_address)  # the workers import and compile once, untimed
        worker_seconds = 0.0
        for r in range(rounds):
            for engine in ("pool", "dask"):
                out = Path(tmp) / f"{engine}{r}.h5"
                t0 = time.perf_counter()
                run = generate(cfg, out, workers=2, progress=False,
                               dask=cluster.scheduler_address if engine == "dask" else None)
                bench.rates[engine].append(run.samples / (time.perf_counter() - t0))
                if engine == "dask":
                    worker_seconds += sum(v for k, v in run.timings.items() if k != "assemble")
                bench.file_bytes_per_sample = out.stat().st_size / samples
                out.unlink()
        bench.block_seconds = worker_seconds / rounds / -(-samples // cfg.block_size)
        probe = Path(tmp) / "parts.h5"
        arrays = SampleGenerator(cfg).block(0)
        parts = PartialRun(partial_dir(probe))
        parts.create({"probe": True})
        parts.write_block(0, arrays)
        bench.part_bytes_per_sample = parts.block_path(0).stat().st_size / cfg.block_size
    return bench


def format_report(b: DaskBench) -> str:
    return "\n".join([
        f"dask benchmark: {b.samples} samples, blocks of {b.block_size}, 2 local worker processes each",
        f"  process pool: {b.rate('pool'):.0f} samples/s   dask: {b.rate('dask'):.0f} samples/s (median of "
        f"{len(b.rates['pool'])} rounds each)",
        f"  per block: {b.block_seconds:.3f} worker s; per sample: {b.part_bytes_per_sample / 1024:.1f} KiB of part "
        f"file, {b.file_bytes_per_sample / 1024:.1f} KiB of finished file",
        *(f"  {t.line()}" for t in b.targets())])
