"""The generation benchmark: end-to-end throughput beside a render-only baseline, and beside
end-to-end generation with a baseline renderer (gl, the default before the analytic renderer), all
in the same run.

The render-only loop draws each sample's scene and renders it, nothing else, in the same kind of
spawned worker pool as `generate`, so the two differ only by the labelling and writing work.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from depthnav.bench_targets import Target, require_count
from depthnav.config import GenerateConfig, dump_yaml, from_dict, load_config
from depthnav.engines import SpawnPool, Task
from depthnav.generate.blocks import STAGES
from depthnav.generate.stage import generate, sample_rng
from depthnav.scene import sample_obstacles
from depthnav.sensor import make_renderer


@dataclass
class BenchResult:
    samples: int
    renderer: str
    render_only: dict[int, float]
    """Samples/s of the render-only loop by worker count."""
    end_to_end: dict[int, float]
    """Samples/s of `generate` (wall clock, file written) by worker count."""
    shares: dict[str, float]
    """Each stage's share of the summed worker time in the 2-worker run, plus assembly."""
    baseline: dict[str, float] = field(default_factory=dict)
    """End-to-end samples/s at 2 workers with each baseline renderer, same run."""

    def targets(self) -> list[Target]:
        """End to end keeps up with rendering alone (issue 20: 0.80 of the renderer's own rate),
        two workers nearly double one, and end to end is at least 2x the baseline renderer's."""
        out = [
            Target("end to end / render-only at 2 workers", self.end_to_end[2] / self.render_only[2], ">=", 0.80),
            Target("end to end, 2 workers / 1 worker", self.end_to_end[2] / self.end_to_end[1], ">=", 1.70),
        ]
        for name, rate in self.baseline.items():
            out.append(Target(f"end to end at 2 workers, {self.renderer} / {name}", self.end_to_end[2] / rate,
                              ">=", 2.0, "x"))
        return out


def _render_range(args: tuple[str, int, int]) -> int:
    config_yaml, start, stop = args
    import yaml

    cfg = from_dict(GenerateConfig, yaml.safe_load(config_yaml))
    renderer = make_renderer(cfg.renderer, cfg.robot, cfg.camera, cfg.scene.n_cans)
    for index in range(start, stop):
        renderer.render(sample_obstacles(cfg.scene, cfg.robot, sample_rng(cfg, index)))
    renderer.close()
    return stop - start


def render_only(cfg: GenerateConfig, workers: int) -> float:
    """Samples/s of drawing and rendering ``cfg.samples`` scenes in ``workers`` spawned processes."""
    step = -(-cfg.samples // workers)
    jobs = [(dump_yaml(cfg), s, min(s + step, cfg.samples)) for s in range(0, cfg.samples, step)]
    started = time.perf_counter()
    pool = SpawnPool(workers)  # spawned even for one worker, as in the end-to-end runs
    try:
        done = sum(pool.map(Task(_range_renderer, ()), jobs, ordered=False))
    finally:
        pool.close()
    return done / (time.perf_counter() - started)


def _range_renderer() -> Callable[[tuple[str, int, int]], int]:
    """A render-only worker (what :class:`~depthnav.engines.Task` factories return)."""
    return _render_range


def run_benchmark(samples: int, renderer: str, config: Path | None, baseline: str | None = "gl") -> BenchResult:
    """Render-only and end-to-end samples/s at 1 and 2 workers over ``samples`` samples each, and
    end to end at 2 workers with the ``baseline`` renderer (None, or the same renderer: none)."""
    require_count("samples", samples)
    cfg = load_config(GenerateConfig, config, [f"samples={samples}", f"renderer={renderer}"])
    result = BenchResult(samples, renderer, {}, {}, {})
    with tempfile.TemporaryDirectory() as tmp:
        if baseline is not None and baseline != renderer:
            other = load_config(GenerateConfig, config, [f"samples={samples}", f"renderer={baseline}"])
            run = generate(other, Path(tmp) / "bench_baseline.h5", workers=2, progress=False)
            result.baseline[baseline] = run.samples / run.seconds
        for workers in (1, 2):
            result.render_only[workers] = render_only(cfg, workers)
            run = generate(cfg, Path(tmp) / f"bench_{workers}.h5", workers=workers, progress=False)
            result.end_to_end[workers] = run.samples / run.seconds
            if workers == 2:
                total = sum(run.timings.values())
                result.shares = {k: v / total for k, v in run.timings.items()}
    return result


def format_report(r: BenchResult) -> str:
    lines = [
        f"generate benchmark: {r.samples} samples, renderer {r.renderer}",
        f"{'':24}{'1 worker':>12}{'2 workers':>12}",
        f"{'render-only (baseline)':24}{r.render_only[1]:>10.0f}/s{r.render_only[2]:>10.0f}/s",
        f"{'end to end (generate)':24}{r.end_to_end[1]:>10.0f}/s{r.end_to_end[2]:>10.0f}/s",
        *(f"{'end to end, ' + name:24}{'':>12}{rate:>10.0f}/s" for name, rate in r.baseline.items()),
        *(t.line() for t in r.targets()),
        "stage shares of the 2-worker run's time (workers summed, assembly in the main process):",
    ]
    for stage in (*STAGES, "assemble"):
        lines.append(f"  {stage:<18}{100 * r.shares.get(stage, 0.0):6.1f} %")
    return "\n".join(lines)
