"""The dask generation benchmark: `generate` on a running dask cluster of 2 local worker
processes beside the built-in pool of 2 workers, same config, same run, alternating rounds.

The cluster is started once before the timed runs (as a user's scheduler would be running), so
both engines are timed from the command's start to the finished file. Also reported, for
estimating larger runs: the worker seconds per block, the bytes per sample of the part files and
of the finished files, and the assembly each engine leaves to the client process:

- the pool: its client writes every sample into the file (one writer; the old dask client did the
  same), so its ``assemble`` seconds grow with the samples;
- dask: the workers write the shard files; the client merges each shard's statistics summary and
  writes the file of virtual datasets, so its seconds grow with the shards.

The projection takes 2 local workers as one machine: generation at M machines is the worker
seconds per sample (the dask run's, shard writing included) times PROJECT_SAMPLES over 2 M
workers; assembly is the client's seconds scaled to PROJECT_SAMPLES (per sample for the one
writer, per shard of the default size for dask, plus the one shard written after the last block).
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
from depthnav.generate.shards import DASK_SHARD_BLOCKS, shard_dir
from depthnav.generate.stage import GenerateResult, SampleGenerator, generate

PROJECT_SAMPLES = 10_000_000
"""The run the projection is for (the README's cluster example)."""
PROJECT_MACHINES = (10, 100)
BENCH_SHARD_BLOCKS = 8
"""Blocks per shard in the timed dask runs: several shards per run, so the client's cost per
shard is measured (a power of two, as the default, so each shard sends one statistics node)."""


@dataclass
class DaskBench:
    samples: int
    block_size: int
    rates: dict[str, list[float]] = field(default_factory=dict)
    """Engine -> samples/s of each round."""
    assemble: dict[str, list[float]] = field(default_factory=dict)
    """Engine -> the client's assembly seconds of each round."""
    worker_seconds: list[float] = field(default_factory=list)
    """Worker seconds of each dask round (every stage and the shard files)."""
    shard_seconds: list[float] = field(default_factory=list)
    """Worker seconds spent writing shard files, each dask round."""
    file_bytes_per_sample: dict[str, float] = field(default_factory=dict)
    part_bytes_per_sample: float = 0.0

    @property
    def shard_size(self) -> int:
        return BENCH_SHARD_BLOCKS * self.block_size

    @property
    def block_seconds(self) -> float:
        """Worker seconds per block (all stages and the shard files), from the dask runs."""
        return statistics.median(self.worker_seconds) / -(-self.samples // self.block_size)

    def rate(self, engine: str) -> float:
        return statistics.median(self.rates[engine])

    def generation(self, machines: int) -> float:
        """Projected seconds of generation for PROJECT_SAMPLES on ``machines`` x 2 workers."""
        return self.block_seconds / self.block_size * PROJECT_SAMPLES / (2 * machines)

    def assembly(self, engine: str) -> float:
        """Projected seconds of the client's assembly of PROJECT_SAMPLES (dask: plus the last shard)."""
        seconds = statistics.median(self.assemble[engine])
        if engine == "pool":
            return seconds / self.samples * PROJECT_SAMPLES
        measured = -(-self.samples // self.shard_size)
        default = DASK_SHARD_BLOCKS * self.block_size
        last_shard = statistics.median(self.shard_seconds) / self.samples * default
        return seconds / measured * -(-PROJECT_SAMPLES // default) + last_shard

    def targets(self) -> list[Target]:
        return [Target("dask (2 local workers) / process pool (2 workers)", self.rate("dask") / self.rate("pool"),
                       ">=", 0.90),
                *(Target(f"projected assembly / generation at {m} machines (dask)",
                         100 * self.assembly("dask") / self.generation(m), "<=", 10.0, " %", 1)
                  for m in PROJECT_MACHINES)]


def _timed(cfg: GenerateConfig, out: Path, engine: str, address: str, shard_size: int) -> tuple[GenerateResult, float]:
    t0 = time.perf_counter()
    run = generate(cfg, out, workers=2, progress=False, dask=address if engine == "dask" else None,
                   shard_size=shard_size if engine == "dask" else 0)
    return run, time.perf_counter() - t0


def _bytes(out: Path) -> int:
    shards = shard_dir(out)
    return out.stat().st_size + (sum(p.stat().st_size for p in shards.iterdir()) if shards.is_dir() else 0)


def run_benchmark(samples: int = 2000, rounds: int = 2) -> DaskBench:
    require_count("samples", samples)
    require_count("rounds", rounds)
    try:
        from dask.distributed import LocalCluster
    except ImportError:
        raise DepthnavError("the dask benchmark needs dask.distributed: pip install 'depthnav[cluster]'") from None
    cfg = load_config(GenerateConfig, None, [f"samples={samples}"])
    bench = DaskBench(samples, cfg.block_size, {"pool": [], "dask": []}, {"pool": [], "dask": []})
    with tempfile.TemporaryDirectory() as tmp, LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                                             dashboard_address=None) as cluster:
        generate(load_config(GenerateConfig, None, ["samples=100"]), Path(tmp) / "warm.h5", progress=False,
                 dask=cluster.scheduler_address)  # the workers import and compile once, untimed
        for r in range(rounds):
            for engine in ("pool", "dask"):
                out = Path(tmp) / f"{engine}{r}.h5"
                run, seconds = _timed(cfg, out, engine, cluster.scheduler_address, bench.shard_size)
                bench.rates[engine].append(run.samples / seconds)
                bench.assemble[engine].append(run.timings["assemble"])
                if engine == "dask":
                    bench.worker_seconds.append(sum(v for k, v in run.timings.items() if k != "assemble"))
                    bench.shard_seconds.append(run.timings["shards"])
                bench.file_bytes_per_sample[engine] = _bytes(out) / samples
    with tempfile.TemporaryDirectory() as tmp:
        probe = Path(tmp) / "parts.h5"
        arrays = SampleGenerator(cfg).block(0)
        parts = PartialRun(partial_dir(probe))
        parts.create({"probe": True})
        parts.write_block(0, arrays)
        bench.part_bytes_per_sample = parts.block_path(0).stat().st_size / cfg.block_size
    return bench


def format_report(b: DaskBench) -> str:
    minutes = {m: b.generation(m) / 60 for m in PROJECT_MACHINES}
    return "\n".join([
        f"dask benchmark: {b.samples} samples, blocks of {b.block_size}, 2 local worker processes each "
        f"(dask: shards of {b.shard_size})",
        f"  process pool: {b.rate('pool'):.0f} samples/s   dask: {b.rate('dask'):.0f} samples/s (median of "
        f"{len(b.rates['pool'])} rounds each)",
        f"  client assembly: pool (one writer) {statistics.median(b.assemble['pool']):.2f} s, dask (virtual "
        f"datasets) {statistics.median(b.assemble['dask']):.3f} s; shard files written by the dask workers "
        f"{statistics.median(b.shard_seconds):.2f} worker s",
        f"  per block: {b.block_seconds:.3f} worker s; per sample: {b.part_bytes_per_sample / 1024:.1f} KiB of part "
        f"file, {b.file_bytes_per_sample['pool'] / 1024:.1f} KiB of finished file (dask: "
        f"{b.file_bytes_per_sample['dask'] / 1024:.1f} KiB with its shards)",
        f"  projection, {PROJECT_SAMPLES:,} samples, a machine = 2 such workers: generation "
        + ", ".join(f"{minutes[m]:.1f} min at {m} machines" for m in PROJECT_MACHINES)
        + f"; assembly by one writer {b.assembly('pool') / 60:.1f} min, by dask shards and virtual datasets "
        f"{b.assembly('dask'):.1f} s (default shards of {DASK_SHARD_BLOCKS * b.block_size})",
        *(f"  {t.line()}" for t in b.targets())])
