"""The episode clocks: each timing column measures what its name says, they account for the
episode's wall time, and warm-up happens before any clock, once per process, planner and mode."""

import time

import pytest

from depthnav.config import GenerateConfig, NavigateConfig, load_config
from depthnav.navigate.episode import TIMING_PARTS
from depthnav.navigate.results import TIMING_COLUMNS, row
from depthnav.navigate.routing.route import shortest_length
from depthnav.navigate.runner import EpisodeRunner
from depthnav.navigate.specs import EpisodeSpec, spec_world

OWN = ("render", "mapping", "local", "global", "simulation")
"""The clocks that do not overlap (inference, generation, checking and fallback lie inside local)."""


@pytest.fixture(scope="module")
def runner():
    cfg = load_config(NavigateConfig, None, ["world=sector_sparse", "sector.sectors_x=2", "sector.sectors_y=1",
                                             "sector.sparse_objects=2", "sector.pairs=1", "renderer=raycast"])
    return EpisodeRunner(cfg, GenerateConfig(), {})


def _spec(planner: str, knowledge: str) -> EpisodeSpec:
    return EpisodeSpec(0, planner, knowledge, "-", 0, 0, 5)


def test_the_clocks_account_for_the_episode_and_nest_as_documented(runner):
    spec_world(runner.cfg, runner.embodiment, _spec("exhaustive", "costmap"))  # the world is built (and cached) first
    shortest_length(spec_world(runner.cfg, runner.embodiment, _spec("exhaustive", "costmap")), runner.embodiment.robot,
                    runner.cfg.planner.route.resolution)  # so is SPL's reference, an evaluation cost
    started = time.perf_counter()
    _, result = runner.run(_spec("exhaustive", "costmap"))
    wall = time.perf_counter() - started - result.warmup_seconds
    t = result.timings
    assert set(t) == set(TIMING_PARTS)
    assert all(t[part] > 0 for part in ("render", "mapping", "local", "generation", "checking", "global",
                                        "simulation"))
    assert t["inference"] == 0.0 and t["fallback"] == 0.0  # exhaustive search has neither
    assert t["generation"] + t["checking"] <= t["local"]  # parts of the planner's own call
    assert sum(result.plan_seconds) == pytest.approx(t["local"])
    assert len(result.plan_seconds) == result.replannings
    # The non-overlapping clocks cover most of the episode's wall time and never exceed it.
    covered = sum(t[part] for part in OWN)
    assert 0.6 * wall < covered <= wall


def test_warm_up_runs_once_per_planner_and_mode_before_the_clocks(runner):
    first = runner.run(_spec("dwa", "perception"))[1]
    again = runner.run(_spec("dwa", "perception"))[1]
    other = runner.run(_spec("dwa", "costmap"))[1]
    assert first.warmup_seconds > 0 and again.warmup_seconds == 0.0 and other.warmup_seconds > 0
    # The warm-up drive is discarded: the same episode gives the same outcome and path either way.
    assert (first.outcome, first.path_length, first.replannings) == (again.outcome, again.path_length,
                                                                     again.replannings)


def test_the_csv_columns_sum_the_clocks_they_name(runner):
    spec, result = runner.run(_spec("exhaustive", "perception"))
    line = row(runner.cfg, spec, result)
    n = result.replannings
    assert line["sensing_ms_per_replanning"] == pytest.approx(
        1000 * (result.timings["render"] + result.timings["mapping"]) / n, abs=1e-3)
    assert line["local_planning_ms_per_replanning"] == pytest.approx(1000 * result.timings["local"] / n, abs=1e-3)
    assert line["global_planning_ms_per_replanning"] == pytest.approx(1000 * result.timings["global"] / n, abs=1e-3)
    assert set(TIMING_COLUMNS) <= set(line) and "planning_ms_per_replanning" not in line


def test_world_benchmark_times_every_item_beside_what_it_replaced():
    from depthnav.navigate.bench_world import ITEMS, format_report, run_benchmark

    bench = run_benchmark(repeats=1)
    assert set(bench.now) == set(bench.before) == set(ITEMS)
    assert all(ms > 0 for ms in (*bench.now.values(), *bench.before.values()))
    assert bench.solids > 50  # sector_dense: its objects and walls
    printed = [line.strip() for line in format_report(bench).splitlines() if "(target " in line]
    assert printed == [t.line() for t in bench.targets()]
    assert [t.name for t in bench.targets()] == ["bumper, one pose in sector_dense", "global plan, 12 x 12 m at 5 cm"]
