"""Benchmark targets and `depthnav bench ... --check`: the logic and the plumbing, never a timing."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from conftest import assert_one_line_error, cli
from depthnav.bench_targets import Target, check, missed, require_arch, require_count
from depthnav.errors import DepthnavError


@pytest.mark.parametrize(("op", "value", "met"), [
    (">=", 0.60, True), (">=", 0.61, True), (">=", 0.59, False),
    ("<=", 1.00, True), ("<=", 0.99, True), ("<=", 1.01, False),
])
def test_target_meets_at_the_boundary_for_both_ops(op, value, met):
    limit = 0.60 if op == ">=" else 1.00
    target = Target("ratio", value, op, limit)
    assert target.met is met
    assert target.line() == f"ratio: {value:.2f} (target {op} {limit:.2f}) {'ok' if met else 'MISSED'}"


def test_target_checks_the_value_as_printed():
    # 0.596 prints as 0.60, so it meets ">= 0.60"; 0.594 prints as 0.59 and misses.
    assert Target("r", 0.596, ">=", 0.60).met and Target("r", 0.596, ">=", 0.60).line().endswith("0.60) ok")
    assert not Target("r", 0.594, ">=", 0.60).met
    assert Target("cost", 4.96, "<=", 5.0, " %", digits=1).line() == "cost: 5.0 % (target <= 5.0 %) ok"
    assert Target("speed-up", 9.94, ">=", 10.0, "x", digits=1).line() == "speed-up: 9.9x (target >= 10.0x) MISSED"


def test_check_names_the_missed_targets():
    ok = Target("first", 2.0, ">=", 1.0)
    low = Target("second", 0.5, ">=", 1.0)
    high = Target("third", 3.0, "<=", 1.0)
    assert check("generate", [ok]) is None and check("navigate", []) is None
    assert missed([ok, low, high]) == [low, high]
    assert check("export", [ok, low, high]) == "bench export: 2 target(s) missed: second, third"


def test_argument_checks_name_the_option():
    require_count("steps", 1)
    require_count("barrels", 0, minimum=0)
    require_arch("compact")
    with pytest.raises(DepthnavError, match=r"^--repeats must be >= 1; got 0 \(pass --repeats 1 or more\)$"):
        require_count("repeats", 0)
    with pytest.raises(DepthnavError, match="--arch must be alexnet, compact or compact_small; got 'resnet'"):
        require_arch("resnet")


def test_each_report_prints_its_targets_lines():
    from depthnav.deploy.bench_export import ExportBench, LatencyTable, format_latency_table
    from depthnav.deploy.bench_export import format_report as export_report
    from depthnav.generate.bench import BenchResult
    from depthnav.generate.bench import format_report as generate_report
    from depthnav.learn.bench_train import TrainBench
    from depthnav.learn.bench_train import format_report as train_report
    from depthnav.navigate.bench import NavBench, Row
    from depthnav.navigate.bench import format_report as navigate_report

    gen = BenchResult(100, "analytic", {1: 100.0, 2: 150.0}, {1: 90.0, 2: 114.0}, {"render": 1.0}, {"gl": 50.0})
    assert [t.name for t in gen.targets()] == ["end to end / render-only at 2 workers",
                                               "end to end, 2 workers / 1 worker",
                                               "end to end at 2 workers, analytic / gl"]
    assert [t.met for t in gen.targets()] == [False, False, True]  # 0.76 < 0.80; 1.27 < 1.70; 2.28 >= 2
    alexnet = TrainBench("cpu", "alexnet", 64, 2, 96.0, 100.0, 2000.0, 500.0, 600, load_seconds=1.0)
    compact = TrainBench("cpu", "compact", 64, 2, 90.0, 100.0, 2000.0, 500.0, 600, load_seconds=1.0,
                         augment_seconds_per_batch=0.1)
    run = "35-epoch run, real / in-memory tensors (projected)"
    assert [t.name for t in alexnet.targets()] == ["data path cost", run, "--freeze-backbone epoch speed-up"]
    # 4.0 %; (1 s + 35 x 6.25 s) / (35 x 6 s) = 1.05x; 20.8x
    assert [t.met for t in alexnet.targets()] == [True, True, True]
    assert alexnet.run_ratio() == pytest.approx((1.0 + 35 * 600 / 96.0) / (35 * 600 / 100.0))
    assert [(t.name, t.met) for t in compact.targets()] == [  # 10 %, 1.11x, 0.1 s / 0.64 s = 15.6 %
        ("data path cost", False), (run, False), ("kinect augmentation / training step", False)]
    export = ExportBench("compact", 2, {"eager": (1.0, 10.0), "torchscript file": (0.9, 10.0),
                                        "torch.export file": (1.2, 10.0)})
    assert [(t.name, round(t.value, 2), t.met) for t in export.targets()] == [
        ("slowest file latency / eager", 1.2, False)]
    navigate = NavBench("compact", 5, 1)
    for name, kind, p50, p99, loaded in (("exhaustive", "perception", 60.0, 80.0, 90.0),
                                         ("learned_to_goal", "perception", 0.8, 4.0, 9.0),
                                         ("learned_gaussian", "perception", 2.5, 5.0, 6.0),
                                         ("exhaustive", "costmap", 8.0, 12.0, 14.0),
                                         ("learned_to_goal", "costmap", 9.0, 11.0, 12.0)):
        navigate.rows[(name, kind)] = Row(5.0, {"inference": 1.0, "generation": 0.5, "checking": 0.5,
                                                "fallback": 0.0, "sensing": 3.0},
                                          {"quiet": p50, "loaded": p50}, {"quiet": p99, "loaded": loaded})
    assert [(t.name, t.met) for t in navigate.targets()] == [
        ("learned to-goal PiPS local planning p50", True), ("learned to-goal PiPS local planning p99", True),
        ("exhaustive-200 / learned to-goal PiPS p50", True),  # 75x
        ("learned to-goal PiPS p99 loaded / quiet", False),  # 2.25x
        ("learned to-goal cost-map local planning p50", False),  # 9 ms > 0.8 ms
        ("exhaustive / learned_to_goal perception p50", True), ("exhaustive / learned_gaussian perception p50", True),
        ("exhaustive / learned_to_goal costmap p50", False)]  # 8 / 9 ms; no Gaussian costmap row
    latency = LatencyTable(1, 100, {("eager", "compact"): (2.0, 3.0), ("onnx file (ORT)", "compact"): (0.6, 0.7),
                                    ("eager", "compact_small"): (1.0, 2.0), ("onnx file (ORT)", "compact_small"): (0.3, 0.4)})
    assert [(t.name, t.value, t.met) for t in latency.targets()] == [  # the fastest runtime of each
        ("compact fastest batch-1 ms", 0.6, False), ("compact_small fastest batch-1 ms", 0.3, True)]
    for result, report in ((gen, generate_report), (alexnet, train_report), (compact, train_report),
                           (export, export_report), (navigate, navigate_report), (latency, format_latency_table)):
        printed = [line.strip() for line in report(result).splitlines() if "(target " in line]
        assert printed == [t.line() for t in result.targets()]


def test_the_competing_process_runs_only_as_long_as_it_is_wanted():
    """The navigation benchmark's busy process burns CPU while its block runs, is gone after it,
    and ends by itself when the benchmark's process dies without cleaning up."""
    import os
    import time

    from depthnav.navigate.bench import competing_process

    with competing_process() as busy:
        time.sleep(0.5)
        with open(f"/proc/{busy.pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        assert int(fields[11]) + int(fields[12]) > 0.2 * os.sysconf("SC_CLK_TCK"), fields  # user+sys ticks
        assert busy.poll() is None
    assert busy.returncode is not None
    orphan = ("import os, sys, time\nfrom depthnav.navigate.bench import competing_process\n"
              "with competing_process() as busy:\n    print(busy.pid, flush=True)\n    os._exit(0)\n")
    child = subprocess.run([sys.executable, "-c", orphan], capture_output=True, text=True, timeout=120)
    pid = int(child.stdout.split()[0])
    deadline = time.monotonic() + 10
    while os.path.exists(f"/proc/{pid}") and time.monotonic() < deadline:
        with open(f"/proc/{pid}/stat") as fh:
            if fh.read().rsplit(")", 1)[1].split()[0] == "Z":
                break  # exited, waiting to be reaped by init
        time.sleep(0.1)
    else:
        assert not os.path.exists(f"/proc/{pid}"), "the busy process outlived the benchmark"


def test_bench_targets_import_neither_torch_nor_mujoco():
    code = "import sys, depthnav.bench_targets; print('torch' in sys.modules, 'mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_bench_check_exit_status_follows_the_printed_target():
    proc = cli("bench", "export", "--arch", "compact", "--repeats", "2", "--check")
    lines = [line.strip() for line in proc.stdout.splitlines() if "(target " in line]
    assert len(lines) == 1, proc.stdout + proc.stderr
    match = re.fullmatch(r"slowest file latency / eager: \d+\.\d\d \(target <= 1\.00\) (ok|MISSED)", lines[0])
    assert match, lines[0]
    if match.group(1) == "ok":
        assert proc.returncode == 0 and proc.stderr.strip() == "", proc.stderr
    else:
        assert proc.returncode == 1
        assert_one_line_error(proc, "bench export: 1 target(s) missed: slowest file latency / eager")


@pytest.mark.parametrize(("args", "pattern"), [
    (("export", "--repeats", "0"), "--repeats must be >= 1"),
    (("train", "--steps", "0", "--check"), "--steps must be >= 1"),
    (("train", "--arch", "resnet"), "--arch must be alexnet, compact or compact_small"),
    (("navigate", "--scenes", "0"), "--scenes must be >= 1"),
    (("navigate", "--runtime", "tensorrt"), "--runtime must be eager, torchscript, onnx"),
    (("inference", "--calls", "0"), "--calls must be >= 1"),
    (("inference", "--archs", ","), "--archs must name each architecture once"),
    (("inference", "--archs", "compact,compact"), "--archs must name each architecture once"),
    (("inference", "--archs", "resnet"), "--arch must be alexnet, compact or compact_small"),
    (("ddp", "--batch-size", "1"), "--batch-size must be >= 2"),
    (("generate", "--samples", "0", "--check"), "--samples must be >= 1"),
])
def test_bad_bench_arguments_are_one_line_errors(args, pattern):
    proc = cli("bench", *args)
    assert proc.returncode == 2
    assert_one_line_error(proc, pattern)
