"""The environment and recording benchmarks: their reports, their targets and --check's exit
codes, from figures set here (no timing is asserted), and one-line refusals of bad sizes."""

import pytest

from depthnav.bench_targets import missed, report_and_check
from depthnav.envs import bench as env_bench
from depthnav.navigate import bench_record


def _env(step_ms: float, two_envs: float) -> env_bench.EnvBench:
    b = env_bench.EnvBench(5, 3, 200, "fresh compact (onnx)", load=[(1.0, 1.0, 1.0)] * 2)
    b.ms = {"navigate": 10.0, "env": step_ms, "env, no labels": step_ms - 1, "env, planner's calls excluded": 6.0}
    b.replannings, b.rate = 38, {"1 env": 100.0, "2 envs": two_envs}
    return b


def _record(without: list[float], with_: list[float]) -> bench_record.RecordBench:
    b = bench_record.RecordBench(5, 3, len(without))
    b.walls = {"without": without, "with": with_}
    b.episodes = {"without": 3.0, "with": 3.5, "encoding": 0.3, "writing": 0.2}
    return b


def test_the_environment_targets_are_the_issues_aims():
    met = env_bench.format_report(_env(11.9, 165.0))
    assert "1.19x (target <= 1.20x) ok" in met and "1.65x (target >= 1.60x) ok" in met
    assert [t.name for t in missed(_env(12.5, 150.0).targets())] == ["env step / navigate replanning (learned to-goal, PiPS)",
                      "AsyncVectorEnv 2 envs / 1 env, transitions per second"]


def test_the_recording_target_is_the_ratio_of_the_medians():
    b = _record([10.0, 10.0, 30.0], [10.9, 11.0, 12.0])  # medians 10.0 and 11.0: 1.10, on the limit
    report = bench_record.format_report(b)
    assert "1.10x (target <= 1.10x) ok" in report and "median of 3 fresh processes" in report
    assert not _record([10.0, 10.0], [11.5, 11.5]).targets()[0].met


@pytest.mark.parametrize("main, argv, word", [
    (env_bench.main, ["--scenes", "0"], "--scenes"),
    (env_bench.main, ["--steps", "0"], "--steps"),
    (bench_record.main, ["--rounds", "0"], "--rounds"),
    (bench_record.main, ["--world", "moon"], "--world"),
])
def test_bad_sizes_are_one_line(main, argv, word, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and word in err[0]


def test_check_exits_1_naming_the_missed_target_only_when_asked(capsys):
    b = _record([10.0], [12.0])
    assert report_and_check("record", bench_record.format_report(b), b.targets(), checking=False) == 0
    assert report_and_check("record", bench_record.format_report(b), b.targets(), checking=True) == 1
    out, err = capsys.readouterr()
    assert out.count("1.20x (target <= 1.10x) MISSED") == 2
    assert err.strip() == "error: bench record: 1 target(s) missed: navigate wall time with --record / without"
