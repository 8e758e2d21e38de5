"""The report of a navigation run: the summary table (success rate with a 95% Wilson interval,
checks, and wall ms per replanning by what they measure: local planning, sensing, global planning,
simulation), ``summary.json`` and the points of the Pareto figure; the pictures are
:mod:`depthnav.navigate.plots`'s."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from depthnav.navigate.episode import OUTCOMES
from depthnav.navigate.plots import pareto_chart, success_chart


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a success rate."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(centre - half, 0.0), min(centre + half, 1.0)  # exact 0 and 1 despite rounding


PAPER_SECTOR = {"sector_sparse": (93.3, 57.6), "sector_dense": (70.0, 66.0)}
"""The paper's Table III, learned PiPS to-goal: success %, mean time to goal s (worlds A and B)."""
PAPER_TEB = {"sector_sparse": (86.6, 55.8), "sector_dense": (90.0, 63.4)}
"""The paper's TEB in the same worlds (a ROS C++ planner depthnav does not have)."""


SUMMARY_TIMES = {"local_ms": "local_planning_ms_per_replanning", "sensing_ms": "sensing_ms_per_replanning",
                 "global_ms": "global_planning_ms_per_replanning", "simulation_ms": "simulation_ms_per_replanning"}
"""Summary key -> the episode column it pools: what the planner costs (local), what the sensor
and map cost (sensing), what the route costs (global) and what the simulator costs (simulation)."""


def _pooled(members: list[dict[str, Any]], column: str) -> float:
    """Wall ms per replanning of ``column`` pooled over the episodes' replannings."""
    replans = sum(m["replannings"] for m in members)
    return sum(m[column] * m["replannings"] for m in members) / replans if replans else math.nan


def summarize(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One line per (world, planner, knowledge, density, k, barrels): success rate with its 95%
    CI, mean time to goal of the successes, SPL, trajectories checked, outcome counts, and the
    wall ms per replanning (pooled over the group's replannings) of local planning, sensing, global
    planning and simulation (:data:`SUMMARY_TIMES`)."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for row in rows:
        key = (row.get("world", "forest"), row["planner"], row["knowledge"], row["density"], row["k"], row["barrels"])
        groups.setdefault(key, []).append(row)
    out = []
    for (world, planner, knowledge, density, k, barrels), members in groups.items():
        n = len(members)
        wins = [m for m in members if m["outcome"] == "SUCCEEDED"]
        lo, hi = wilson(len(wins), n)
        out.append({"world": world, "planner": planner, "knowledge": knowledge, "density": density, "k": k,
                    "barrels": barrels, "episodes": n, "success": len(wins) / n, "ci_low": lo, "ci_high": hi,
                    "time_to_goal_s": float(np.mean([m["time_s"] for m in wins])) if wins else math.nan,
                    "spl": float(np.mean([m.get("spl", 0.0) for m in members])),
                    "checked_per_replanning": float(np.mean([m["checked_per_replanning"] for m in members])),
                    **{name: _pooled(members, column) for name, column in SUMMARY_TIMES.items()},
                    **{o.lower(): sum(m["outcome"] == o for m in members) for o in OUTCOMES}})
    return out


def format_summary(summary: list[dict[str, Any]]) -> str:
    lines = [f"{'world':<14}{'planner':<18}{'knowledge':<11}{'zone':<7}{'k':>3}{'barrels':>8}{'n':>5}"
             f"{'success':>9}{'95% CI':>12}{'to goal s':>10}{'SPL':>6}{'checked':>9}{'local ms':>9}{'sense ms':>9}"
             f"{'global ms':>10}{'sim ms':>8}"
             f"  outcomes (S/C/St/T)  paper"]
    for s in summary:
        ci = "[%.0f, %.0f]" % (100 * s["ci_low"], 100 * s["ci_high"])
        paper = ""
        if s["planner"] == "learned_to_goal" and s["knowledge"] == "perception" and s["world"] in PAPER_SECTOR:
            paper = "%.1f%% / %.1f s" % PAPER_SECTOR[s["world"]]
        lines.append(f"{s['world']:<14}{s['planner']:<18}{s['knowledge']:<11}{s['density']:<7}{s['k']:>3}"
                     f"{s['barrels']:>8}{s['episodes']:>5}{100 * s['success']:>8.0f}%{ci:>12}"
                     f"{s['time_to_goal_s']:>10.1f}{s['spl']:>6.2f}{s['checked_per_replanning']:>9.1f}"
                     f"{s['local_ms']:>9.2f}{s['sensing_ms']:>9.2f}{s['global_ms']:>10.2f}{s['simulation_ms']:>8.2f}"
                     f"  {s['succeeded']}/{s['collision']}/{s['stuck']}/{s['timed_out']}"
                     f"{'':>13}{paper}")
    worlds = [w for w in PAPER_TEB if any(s["world"] == w for s in summary)]
    if worlds:
        lines.append("paper, TEB (ROS, not in depthnav): " + "; ".join(
            f"{w} %.1f%% / %.1f s" % PAPER_TEB[w] for w in worlds))
    return "\n".join(lines)


def pareto_points(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One point per (planner, knowledge, k) over every episode of the run: success rate with its
    95% Wilson interval, trajectories checked per replanning and local planning ms per replanning
    (the planner's own call: inference, generation, checking, scoring; sensing, route and
    simulation apart), both pooled over all replannings."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["planner"], row["knowledge"], row["k"]), []).append(row)
    out = []
    for (planner, knowledge, k), members in sorted(groups.items()):
        replans = max(sum(m["replannings"] for m in members), 1)
        wins = sum(m["outcome"] == "SUCCEEDED" for m in members)
        lo, hi = wilson(wins, len(members))
        out.append({"planner": planner, "knowledge": knowledge, "k": k, "episodes": len(members),
                    "success": wins / len(members), "ci_low": lo, "ci_high": hi,
                    "checked_per_replanning": sum(m["trajectories_checked"] for m in members) / replans,
                    "local_ms": _pooled(members, SUMMARY_TIMES["local_ms"]) if replans else 0.0})
    return out


def write_report(rows: list[dict[str, Any]], out: Path) -> str:
    """Write ``summary.json``, ``success.png`` and ``pareto.png`` into ``out``; returns the table
    and where things went."""
    summary = summarize(rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    success_chart(summary, out / "success.png")
    pareto_chart(pareto_points(rows), out / "pareto.png")
    warmup = sum(r.get("warmup_s", 0.0) for r in rows)
    return (format_summary(summary) + "\nms are wall ms per replanning: local = the planner's call (inference, "
            "generation, checking, scoring), sense = render + map update, global = route, sim = stepping and the "
            f"bumper; warm-up before any clock (first calls, per process): {warmup:.1f} s in all"
            f"\nepisodes: {out / 'episodes.csv'}; summary: {out / 'summary.json'}; "
            f"charts: {out / 'success.png'}, {out / 'pareto.png'}")
