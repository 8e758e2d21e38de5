"""Pictures of a navigation run: the success-rate bar chart (the paper's barrel-forest figure)
and a top-down view of one episode with its barrels, path and candidates."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from depthnav.config import NavigateConfig
from depthnav.figures import pyplot, save_figure
from depthnav.navigate.episode import EpisodeResult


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
            lo.append(100 * (s["success"] - s["ci_low"]))
            hi.append(100 * (s["ci_high"] - s["success"]))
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
