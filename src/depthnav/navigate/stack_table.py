"""The README's navigation-stack table from the runs of ``make stack``: one markdown row per world,
barrel count, stack and knowledge mode, one column per planner, each cell the success rate with
its 95% Wilson interval, the mean time to goal of the successes, SPL and the trajectories
checked per replanning.

``python -m depthnav.navigate.stack_table DIR`` reads ``DIR/WORLD/STACK/summary.json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

PLANNERS = ("exhaustive", "dwa", "mppi", "learned_to_goal", "learned_gaussian")
STACKS = ("paper", "seen", "nav2", "visual", "memory")
"""The stacks in table order (the Makefile's ``STACKS``)."""


def cell(entry: dict[str, Any]) -> str:
    """``S% [lo, hi] · t s · SPL · checks`` of one summary entry."""
    t = entry.get("time_to_goal_s")
    time_text = f"{t:.1f} s" if isinstance(t, (int, float)) and t == t else "-"
    return (f"{100 * entry['success']:.0f} [{100 * entry['ci_low']:.0f}, {100 * entry['ci_high']:.0f}] · "
            f"{time_text} · {entry['spl']:.2f} · {entry['checked_per_replanning']:.0f}")


def rows(root: Path) -> list[str]:
    """The table's markdown lines for the runs under ``root``."""
    lines = ["| world | stack | knowledge | " + " | ".join(PLANNERS) + " |",
             "|---|---|---|" + "---|" * len(PLANNERS)]
    for world_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        runs = {s: world_dir / s / "summary.json" for s in STACKS if (world_dir / s / "summary.json").is_file()}
        entries = {s: json.loads(p.read_text()) for s, p in runs.items()}
        counts = sorted({e.get("barrels") for es in entries.values() for e in es}, key=lambda b: (b is None, b))
        for barrels in counts:
            label = world_dir.name if world_dir.name != "forest" else f"forest, {barrels} barrels"
            for stack, found in entries.items():
                for knowledge in ("perception", "costmap"):
                    by_planner = {e["planner"]: e for e in found
                                  if e["knowledge"] == knowledge and e.get("barrels") == barrels}
                    if not by_planner:
                        continue
                    cells = [cell(by_planner[p]) if p in by_planner else "" for p in PLANNERS]
                    lines.append(f"| {label} | {stack} | {knowledge} | " + " | ".join(cells) + " |")
    return lines


def main(argv: list[str]) -> int:
    if len(argv) != 1 or not Path(argv[0]).is_dir():
        print("usage: python -m depthnav.navigate.stack_table DIR (the directory `make stack` wrote)",
              file=sys.stderr)
        return 2
    print("\n".join(rows(Path(argv[0]))))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
