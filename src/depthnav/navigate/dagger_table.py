"""The README's DAgger table from the files of ``make dagger``: one row per iteration (model 0 is
the start-pose model), with the on-policy samples it was trained on, its offline top-5 precision
and ROC AUC on start-pose and on-policy test images, and the learned to-goal planner's closed-loop
success (95% Wilson interval) and checks per replanning in each held-out world; then the best
classical planner of ``make stack``'s paper rows in the same worlds, when given.

``python -m depthnav.navigate.dagger_table DAGGER_DIR [STACK_DIR]``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import h5py

CLASSICAL = ("exhaustive", "dwa", "mppi")


def _offline(root: Path) -> dict[str, list[dict[str, Any]]]:
    """Test set -> one metrics dict per model in iteration order (the prior's column left out), from
    ``eval/offline_<name>.json``."""
    out = {}
    for path in sorted((root / "eval").glob("offline_*.json")):  # 0start first, then each on-policy set
        columns = json.loads(path.read_text())["columns"]
        name = path.stem[len("offline_"):].lstrip("0")
        out[name] = [v for k, v in columns.items() if not k.startswith("baseline")]
    return out


def _worlds(root: Path, iteration: int) -> dict[str, list[dict[str, Any]]]:
    """Held-out world -> the learned planner's summary entries (one per barrel count)."""
    found = {}
    for summary in sorted((root / "eval" / f"iter{iteration}").glob("*/summary.json")):
        found[summary.parent.name] = json.loads(summary.read_text())
    return found


def _label(world: str, entry: dict[str, Any]) -> str:
    return f"{world} {entry['barrels']}" if world == "forest" else world


def success_cell(entry: dict[str, Any]) -> str:
    """``S% [lo, hi] · checks`` of one summary entry."""
    return (f"{100 * entry['success']:.0f} [{100 * entry['ci_low']:.0f}, {100 * entry['ci_high']:.0f}] · "
            f"{entry['checked_per_replanning']:.0f}")


def _onpolicy_samples(root: Path, iteration: int) -> int:
    """On-policy samples model ``iteration`` was trained on (those of every earlier iteration)."""
    total = 0
    for i in range(iteration):
        for path in sorted((root / f"iter{i}").glob("onpolicy_*.h5")):
            with h5py.File(path, "r") as f:
                total += int(f.attrs["n_samples"])
    return total


def rows(root: Path, stack: Path | None = None) -> list[str]:
    """The table's markdown lines."""
    offline = _offline(root)
    iterations = sorted(int(p.name[4:]) for p in (root / "eval").glob("iter*") if p.name[4:].isdigit())
    worlds = _worlds(root, iterations[0]) if iterations else {}
    columns = [_label(w, e) for w, entries in worlds.items() for e in entries]
    head = ["model", "on-policy samples"] + [f"top-5 / AUC, {n.replace('_', ' ')}" for n in offline] + columns
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i in iterations:
        cells = [f"DAgger {i}" if i else "start-pose (0)", str(_onpolicy_samples(root, i))]
        for name in offline:
            m = offline[name][i] if i < len(offline[name]) else None
            cells.append(f"{m['top5_precision']:.3f} / {m['roc_auc']:.3f}" if m else "")
        for entries in _worlds(root, i).values():
            cells += [success_cell(e) for e in entries]
        lines.append("| " + " | ".join(cells) + " |")
    if stack is not None:
        lines.append(_classical(stack, worlds, len(offline)))
    return lines


def _classical(stack: Path, worlds: dict[str, list[dict[str, Any]]], n_offline: int) -> str:
    """The best classical planner's row (``make stack``'s paper stack, PiPS) in the same worlds."""
    cells = ["best classical (paper stack)", ""] + [""] * n_offline
    for world, entries in worlds.items():
        path = stack / world / "paper" / "summary.json"
        found = json.loads(path.read_text()) if path.is_file() else []
        for entry in entries:
            rivals = [e for e in found if e["planner"] in CLASSICAL and e["knowledge"] == "perception"
                      and e.get("barrels") == entry.get("barrels")]
            best = max(rivals, key=lambda e: e["success"], default=None)
            cells.append(f"{best['planner']} {success_cell(best)}" if best else "")
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str]) -> int:
    if not 1 <= len(argv) <= 2 or not all(Path(a).is_dir() for a in argv):
        print("usage: python -m depthnav.navigate.dagger_table DAGGER_DIR [STACK_DIR] (the directories "
              "`make dagger` and `make stack` wrote)", file=sys.stderr)
        return 2
    print("\n".join(rows(Path(argv[0]), Path(argv[1]) if len(argv) == 2 else None)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
