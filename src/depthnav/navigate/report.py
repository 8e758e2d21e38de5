"""The report of a navigation run: the summary table (success rate with a 95% Wilson interval,
checks and planning time per replanning), ``summary.json``, the success-rate bar chart (the
paper's barrel-forest figure) and the top-down picture of one episode."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from depthnav.config import NavigateConfig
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


def summarize(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One line per (planner, knowledge, density, k, barrels): success rate with its 95% CI,
    trajectories checked and planning time per replanning, outcome counts."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["planner"], row["knowledge"], row["density"], row["k"], row["barrels"]), []).append(row)
    out = []
    for (planner, knowledge, density, k, barrels), members in groups.items():
        n = len(members)
        wins = sum(m["outcome"] == "SUCCEEDED" for m in members)
        lo, hi = wilson(wins, n)
        out.append({"planner": planner, "knowledge": knowledge, "density": density, "k": k, "barrels": barrels,
                    "episodes": n, "success": wins / n, "ci_low": lo, "ci_high": hi,
                    "checked_per_replanning": float(np.mean([m["checked_per_replanning"] for m in members])),
                    "planning_ms": float(np.mean([m["planning_ms_per_replanning"] for m in members])),
                    **{o.lower(): sum(m["outcome"] == o for m in members) for o in OUTCOMES}})
    return out


def format_summary(summary: list[dict[str, Any]]) -> str:
    lines = [f"{'planner':<18}{'knowledge':<11}{'forest':<8}{'k':>3}{'barrels':>8}{'n':>5}"
             f"{'success':>9}{'95% CI':>15}{'checked':>9}{'plan ms':>9}  outcomes (S/C/St/T)"]
    for s in summary:
        ci = "[%.0f, %.0f]" % (100 * s["ci_low"], 100 * s["ci_high"])
        lines.append(f"{s['planner']:<18}{s['knowledge']:<11}{s['density']:<8}{s['k']:>3}{s['barrels']:>8}"
                     f"{s['episodes']:>5}{100 * s['success']:>8.0f}%{ci:>15}"
                     f"{s['checked_per_replanning']:>9.1f}{s['planning_ms']:>9.1f}  "
                     f"{s['succeeded']}/{s['collision']}/{s['stuck']}/{s['timed_out']}")
    return "\n".join(lines)


def success_chart(summary: list[dict[str, Any]], out: Path) -> None:
    """Grouped bars: success rate (with 95% CI) per planner and knowledge, per barrel count."""
    plt = pyplot()
    names = sorted({(s["planner"], s["knowledge"], s["k"]) for s in summary})
    counts = sorted({s["barrels"] for s in summary})
    lookup = {(s["planner"], s["knowledge"], s["k"], s["barrels"]): s for s in summary}
    fig, ax = plt.subplots(figsize=(max(7, 0.5 * len(names) * len(counts) + 3), 4.5))
    width = 0.8 / max(len(names), 1)
    for i, name in enumerate(names):
        xs, ys, lo, hi = [], [], [], []
        for j, b in enumerate(counts):
            s = lookup.get((*name, b))
            if s is None:
                continue
            xs.append(j + (i - (len(names) - 1) / 2) * width)
            ys.append(100 * s["success"])
            lo.append(max(100 * (s["success"] - s["ci_low"]), 0.0))
            hi.append(max(100 * (s["ci_high"] - s["success"]), 0.0))
        label = f"{name[0]} ({name[1]}" + (f", k={name[2]})" if name[0].startswith("learned") else ")")
        ax.bar(xs, ys, width, yerr=[lo, hi], capsize=2, label=label)
    ax.set_xticks(range(len(counts)), [f"{b} barrels" for b in counts])
    ax.set_ylabel("success rate (%), 95% CI")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("barrel forest: success rate by planner")
    fig.tight_layout()
    save_figure(fig, out)


def episode_plot(cfg: NavigateConfig, barrels: np.ndarray, result: EpisodeResult, title: str, out: Path) -> None:
    """Top-down: barrels, start and goal, every replanning's candidates (thin) and the path."""
    plt = pyplot()
    from matplotlib.patches import Circle

    fig, ax = plt.subplots(figsize=(10, 6.5))
    for cands in result.candidates:
        for c in cands:
            ax.plot(c[:, 0], c[:, 1], color="tab:blue", alpha=0.08, linewidth=0.6)
    for x, y, r, _ in barrels:
        ax.add_patch(Circle((x, y), r, color="tab:brown"))
    if result.path is not None:
        ax.plot(result.path[:, 0], result.path[:, 1], color="black", linewidth=1.8, label="path")
    gx, gy = cfg.forest.goal
    ax.add_patch(Circle((gx, gy), cfg.goal_tolerance, fill=False, color="green", linewidth=1.5))
    ax.plot([0], [0], "o", color="black")
    ax.set_xlim(*cfg.forest.world_x)
    ax.set_ylim(*cfg.forest.world_y)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{title}: {result.outcome} after {result.time:.1f} s, {result.replannings} replannings "
                 "(candidates in blue)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out)


def write_report(rows: list[dict[str, Any]], out: Path) -> str:
    """Write ``summary.json`` and ``success.png`` into ``out``; returns the table and where things went."""
    summary = summarize(rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    success_chart(summary, out / "success.png")
    return (format_summary(summary) + f"\nepisodes: {out / 'episodes.csv'}; summary: {out / 'summary.json'}; "
            f"chart: {out / 'success.png'}")
