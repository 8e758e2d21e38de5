"""The pictures of a navigation run: the success-rate bar chart (the paper's barrel-forest
figure), the Pareto figure (success against checks and planning time per replanning) and the
top-down picture of one episode (walls, objects, global path, the path driven, every
replanning's candidates)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from depthnav.figures import pyplot, save_figure
from depthnav.navigate.episode import EpisodeResult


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


def pareto_chart(points: list[dict[str, Any]], out: Path) -> None:
    """Success (95% CI bars) against trajectories checked per replanning (log axis) and against
    local planning ms per replanning: one marker per planner, knowledge mode and k."""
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
        axes[1].errorbar([p["local_ms"]], [y], yerr=err, label=label, **style)
    axes[0].set_xscale("log")
    axes[0].set_xlabel("trajectories checked per replanning (log)")
    if unchecked:
        axes[0].set_title("no checks, not shown: " + ", ".join(unchecked), fontsize=8)
    axes[1].set_xlabel("local planning ms per replanning (the planner's call; sensing, route, simulation apart)")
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
