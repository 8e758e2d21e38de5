"""The README's DAgger tables from the files of ``make dagger``: offline, one row per model (model
0 is the start-pose model) with the on-policy samples it was trained on and its ROC AUC, top-5
precision and top-5 share of the achievable on start-pose and on-policy test images; closed loop, one row per stack and held-out
world with the learned to-goal planner's success (95% Wilson interval) and checks per
replanning for each model, and the best classical planner of ``make stack`` in the same stack and
world, when its directory is given.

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


def _closed_loop(root: Path, iteration: int) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """(stack, held-out world) -> model ``iteration``'s summary entries (one per barrel count),
    from ``eval/iter<i>/<stack>/<world>/summary.json``."""
    found = {}
    for summary in sorted((root / "eval" / f"iter{iteration}").glob("*/*/summary.json")):
        found[(summary.parent.parent.name, summary.parent.name)] = json.loads(summary.read_text())
    return found


def _label(world: str, entry: dict[str, Any]) -> str:
    return f"forest, {entry['barrels']} barrels" if world == "forest" else world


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


def _iterations(root: Path) -> list[int]:
    return sorted(int(p.name[4:]) for p in (root / "eval").glob("iter*") if p.name[4:].isdigit())


def _model_name(i: int) -> str:
    return f"DAgger {i}" if i else "start-pose (0)"


def offline_cell(metrics: dict[str, Any]) -> str:
    """``AUC · top-5 precision · top-5 of achievable`` of one model on one test set."""
    return (f"{metrics['roc_auc']:.3f} · {metrics['top5_precision']:.3f} · "
            f"{metrics.get('top5_of_achievable', float('nan')):.3f}")


def offline_rows(root: Path) -> list[str]:
    """The offline table: one row per model, top-5 precision / ROC AUC on each test set."""
    offline = _offline(root)
    head = ["model", "on-policy samples"] + [f"{n.replace('_', ' ')}: AUC · top-5 · of achievable" for n in offline]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i in _iterations(root):
        cells = [_model_name(i), str(_onpolicy_samples(root, i))]
        for name in offline:
            m = offline[name][i] if i < len(offline[name]) else None
            cells.append(offline_cell(m) if m else "")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def closed_loop_rows(root: Path, stack: Path | None = None) -> list[str]:
    """The closed-loop table: one row per stack and held-out world (and barrel count), one
    column per model, then the best classical planner of ``make stack`` in that stack and world."""
    iterations = _iterations(root)
    runs = {i: _closed_loop(root, i) for i in iterations}
    head = ["stack", "world"] + [_model_name(i) for i in iterations] + (["best classical"] if stack else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, entries in (runs[iterations[0]].items() if iterations else []):
        for j, entry in enumerate(entries):
            cells = [key[0], _label(key[1], entry)]
            for i in iterations:
                found = runs[i].get(key, [])
                cells.append(success_cell(found[j]) if j < len(found) else "")
            if stack is not None:
                cells.append(_classical(stack, key, entry))
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def rows(root: Path, stack: Path | None = None) -> list[str]:
    """Both tables' markdown lines, a blank line between."""
    return offline_rows(root) + [""] + closed_loop_rows(root, stack)


def _classical(stack: Path, key: tuple[str, str], entry: dict[str, Any]) -> str:
    """The best classical planner (PiPS) of ``make stack``'s run of the same stack and world."""
    path = stack / key[1] / key[0] / "summary.json"
    found = json.loads(path.read_text()) if path.is_file() else []
    rivals = [e for e in found if e["planner"] in CLASSICAL and e["knowledge"] == "perception"
              and e.get("barrels") == entry.get("barrels")]
    best = max(rivals, key=lambda e: e["success"], default=None)
    return f"{best['planner']} {success_cell(best)}" if best else ""


def main(argv: list[str]) -> int:
    if not 1 <= len(argv) <= 2 or not all(Path(a).is_dir() for a in argv):
        print("usage: python -m depthnav.navigate.dagger_table DAGGER_DIR [STACK_DIR] (the directories "
              "`make dagger` and `make stack` wrote)", file=sys.stderr)
        return 2
    print("\n".join(rows(Path(argv[0]), Path(argv[1]) if len(argv) == 2 else None)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
