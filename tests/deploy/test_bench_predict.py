"""The start-up benchmark of `depthnav predict`: its CPU accounting of a child against the
child's own clock, and one real round on an ONNX model."""

from __future__ import annotations

import sys

import pytest

from depthnav.deploy.bench_predict import STARTUP_LIMIT, StartupBench, child_seconds, format_report, run_benchmark
from depthnav.errors import DepthnavError

BURN = "import time\nt = time.process_time()\nwhile time.process_time() - t < 0.3:\n    pass\n"


def test_a_childs_cpu_seconds_are_counted():
    cpu, wall = child_seconds([sys.executable, "-c", BURN])
    assert 0.3 <= cpu <= wall + 0.05  # one thread: its own 0.3 s of CPU, and no more than it took
    with pytest.raises(DepthnavError, match="failed .*ZeroDivisionError"):
        child_seconds([sys.executable, "-c", "1 / 0"])


def test_the_report_and_target():
    bench = StartupBench(3, {"python -c pass": (0.01, 0.02), "predict, onnx model": (1.61, 2.0)})
    assert [t.met for t in bench.targets()] == [False] and bench.targets()[0].limit == STARTUP_LIMIT
    assert "  predict, onnx model                   1.61    2.00" in format_report(bench).splitlines()
    assert StartupBench(1, {"predict, torchscript model": (3.0, 4.0)}).targets() == []


def test_one_round_on_an_onnx_model():
    pytest.importorskip("onnxruntime")
    bench = run_benchmark(1, ("onnx",))
    assert list(bench.rows) == ["python -c pass", "python -c 'import onnxruntime'", "predict, onnx model"]
    base, runtime, predict = (bench.rows[k][0] for k in bench.rows)
    assert base < runtime < predict  # the command costs more than its runtime alone
