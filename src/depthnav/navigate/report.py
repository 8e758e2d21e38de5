"""The report of a navigation run: the summary table (success rate with a 95% Wilson interval,
checks and planning time per replanning), ``summary.json``, the success-rate bar chart (the
paper's barrel-forest figure), the Pareto figure (success against checks and planning time per
replanning) and the top-down picture of one episode."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from depthnav.figures import pyplot, save_figure
from depthnav.navigate.episode import OUTCOMES, EpisodeResult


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


def summarize(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One line per (world, planner, knowledge, density, k, barrels): success rate with its 95%
    CI, mean time to goal of the successes, SPL, trajectories checked and planning time per
    replanning, outcome counts."""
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
                    "planning_ms": float(np.mean([m["planning_ms_per_replanning"] for m in members])),
                    **{o.lower(): sum(m["outcome"] == o for m in members) for o in OUTCOMES}})
    return out


def format_summary(summary: list[dict[str, Any]]) -> str:
    lines = [f"{'world':<14}{'planner':<18}{'knowledge':<11}{'zone':<7}{'k':>3}{'barrels':>8}{'n':>5}"
             f"{'success':>9}{'95% CI':>12}{'to goal s':>10}{'SPL':>6}{'checked':>9}{'plan ms':>9}"
             f"  outcomes (S/C/St/T)  paper"]
    for s in summary:
        ci = "[%.0f, %.0f]" % (100 * s["ci_low"], 100 * s["ci_high"])
        paper = ""
        if s["planner"] == "learned_to_goal" and s["knowledge"] == "perception" and s["world"] in PAPER_SECTOR:
            paper = "%.1f%% / %.1f s" % PAPER_SECTOR[s["world"]]
        lines.append(f"{s['world']:<14}{s['planner']:<18}{s['knowledge']:<11}{s['density']:<7}{s['k']:>3}"
                     f"{s['barrels']:>8}{s['episodes']:>5}{100 * s['success']:>8.0f}%{ci:>12}"
                     f"{s['time_to_goal_s']:>10.1f}{s['spl']:>6.2f}{s['checked_per_replanning']:>9.1f}"
                     f"{s['planning_ms']:>9.1f}  {s['succeeded']}/{s['collision']}/{s['stuck']}/{s['timed_out']}"
                     f"{'':>13}{paper}")
    worlds = [w for w in PAPER_TEB if any(s["world"] == w for s in summary)]
    if worlds:
        lines.append("paper, TEB (ROS, not in depthnav): " + "; ".join(
            f"{w} %.1f%% / %.1f s" % PAPER_TEB[w] for w in worlds))
    return "\n".join(lines)


def success_chart(summary: list[dict[str, Any]], out: Path) -> None:
    """Grouped bars: success rate (with 95% CI) per planner and knowledge, per barrel count (the
    forest) or per world."""
    plt = pyplot()
    names = sorted({(s["planner"], s["knowledge"], s["k"]) for s in summary})
    groups = sorted({(s["world"], s["barrels"]) for s in summary})
    lookup = {(s["planner"], s["knowledge"], s["k"], s["world"], s["barrels"]): s for s in summary}
    fig, ax = plt.subplots(figsize=(max(7, 0.5 * len(names) * len(groups) + 3), 4.5))
    width = 0.8 / max(len(names), 1)
    for i, name in enumerate(names):
        xs, ys, lo, hi = [], [], [], []
        for j, g in enumerate(groups):
            s = lookup.get((*name, *g))
            if s is None:
                continue
            xs.append(j + (i - (len(names) - 1) / 2) * width)
            ys.append(100 * s["success"])
            lo.append(max(100 * (s["success"] - s["ci_low"]), 0.0))
            hi.append(max(100 * (s["ci_high"] - s["success"]), 0.0))
        label = f"{name[0]} ({name[1]}" + (f", k={name[2]})" if name[0].startswith("learned") else ")")
        ax.bar(xs, ys, width, yerr=[lo, hi], capsize=2, label=label)
    ax.set_xticks(range(len(groups)), [f"{b} barrels" if w == "forest" else w for w, b in groups])
    ax.set_ylabel("success rate (%), 95% CI")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("success rate by planner")
    fig.tight_layout()
    save_figure(fig, out)


PLAN_PARTS = ("inference_ms_per_replanning", "generation_ms_per_replanning", "checking_ms_per_replanning")


def pareto_points(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One point per (planner, knowledge, k) over every episode of the run: success rate with its
    95% Wilson interval, trajectories checked per replanning and planning ms per replanning
    (inference + generation + checking, rendering apart), both pooled over all replannings."""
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
                    "planning_ms": sum(m[c] * m["replannings"] for m in members for c in PLAN_PARTS) / replans})
    return out


def pareto_chart(points: list[dict[str, Any]], out: Path) -> None:
    """Success (95% CI bars) against trajectories checked per replanning (log axis) and against
    planning ms per replanning: one marker per planner, knowledge mode and k."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True)
    colours = {name: f"C{i}" for i, name in enumerate(sorted({p["planner"] for p in points}))}
    unchecked = []
    for p in points:
        y = 100 * p["success"]
        err = [[max(y - 100 * p["ci_low"], 0.0)], [max(100 * p["ci_high"] - y, 0.0)]]
        label = f"{p['planner']} ({p['knowledge']}" + (f", k={p['k']})" if p["planner"].startswith("learned") else ")")
        style = {"fmt": "o" if p["knowledge"] == "perception" else "s", "color": colours[p["planner"]],
                 "capsize": 3, "markersize": 7}
        if p["checked_per_replanning"] > 0:
            axes[0].errorbar([p["checked_per_replanning"]], [y], yerr=err, label=label, **style)
        else:
            unchecked.append(label)
        axes[1].errorbar([p["planning_ms"]], [y], yerr=err, label=label, **style)
    axes[0].set_xscale("log")
    axes[0].set_xlabel("trajectories checked per replanning (log)")
    if unchecked:
        axes[0].set_title("no checks, not shown: " + ", ".join(unchecked), fontsize=8)
    axes[1].set_xlabel("planning ms per replanning (inference + generation + checking)")
    axes[0].set_ylabel("success rate (%), 95% CI")
    axes[0].set_ylim(0, 105)
    for ax in axes:
        ax.grid(True, alpha=0.3, which="both")
    axes[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle("success against cost: circles perception (PiPS), squares cost map")
    fig.tight_layout()
    save_figure(fig, out)


def draw_world(ax: Any, scene: Any) -> None:
    """The scene's solids top-down: walls dark grey, objects brown (table tops light)."""
    from matplotlib.patches import Circle, Polygon

    n_walls = len(scene.walls)
    for i, (kind, x, y, z0, z1, a, b, yaw) in enumerate(scene.solids.tolist()):
        wall = i >= len(scene.solids) - n_walls
        colour = "0.25" if wall else ("tan" if z0 > 0.2 else "tab:brown")
        if kind == 0:
            ax.add_patch(Circle((x, y), a, color=colour))
        else:
            c, s_ = math.cos(yaw), math.sin(yaw)
            corners = [(x + c * u - s_ * v, y + s_ * u + c * v) for u, v in ((a, b), (-a, b), (-a, -b), (a, -b))]
            ax.add_patch(Polygon(corners, closed=True, color=colour, alpha=0.6 if z0 > 0.2 else 1.0))


def episode_plot(scene: Any, goal_tolerance: float, result: EpisodeResult, title: str, out: Path,
                 route: np.ndarray | None = None) -> None:
    """Top-down: the world's solids, start and goal, every replanning's candidates (thin), the
    global path (dashed) and the path driven."""
    plt = pyplot()
    from matplotlib.patches import Circle

    x0, x1, y0, y1 = scene.bounds
    fig, ax = plt.subplots(figsize=(10, 10 * (y1 - y0 + 0.4) / (x1 - x0 + 0.4) + 0.8))
    for cands in result.candidates:
        for c in cands:
            ax.plot(c[:, 0], c[:, 1], color="tab:blue", alpha=0.08, linewidth=0.6)
    draw_world(ax, scene)
    if route is not None:
        ax.plot(route[:, 0], route[:, 1], "--", color="tab:green", linewidth=1.0, label="global path")
    if result.path is not None:
        ax.plot(result.path[:, 0], result.path[:, 1], color="black", linewidth=1.8, label="path")
    gx, gy = scene.goal
    ax.add_patch(Circle((gx, gy), goal_tolerance, fill=False, color="green", linewidth=1.5))
    ax.plot([scene.start[0]], [scene.start[1]], "o", color="black")
    ax.set_xlim(x0 - 0.2, x1 + 0.2)
    ax.set_ylim(y0 - 0.2, y1 + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{title}: {result.outcome} after {result.time:.1f} s, {result.replannings} replannings "
                 "(candidates in blue)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out)


def write_report(rows: list[dict[str, Any]], out: Path) -> str:
    """Write ``summary.json``, ``success.png`` and ``pareto.png`` into ``out``; returns the table
    and where things went."""
    summary = summarize(rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    success_chart(summary, out / "success.png")
    pareto_chart(pareto_points(rows), out / "pareto.png")
    return (format_summary(summary) + f"\nepisodes: {out / 'episodes.csv'}; summary: {out / 'summary.json'}; "
            f"charts: {out / 'success.png'}, {out / 'pareto.png'}")
