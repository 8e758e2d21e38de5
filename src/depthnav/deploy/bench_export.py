"""The deployment benchmark: batch-1 latency and batch-64 throughput on the CPU of the eager
model, the TorchScript file and the torch.export file, all measured in the same run.

Speed does not depend on the weights, so the networks are freshly initialised (no training run
or dataset needed); the files are written, then loaded back as a user would.
"""

from __future__ import annotations

import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import torch

from depthnav.bench_targets import Target, require_arch, require_count
from depthnav.config import GenerateConfig
from depthnav.deploy.wrapper import DeployedModel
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
