"""Benchmark targets: the figures a benchmark prints beside a limit, and the check that
`depthnav bench ... --check` (and `make bench-check`) applies to them.

A benchmark's result object lists its :class:`Target` objects; its report prints each one's
:meth:`Target.line`, and :func:`check` reads the same objects, so the figure printed and the
figure checked are one number. The check compares the value as printed (rounded to the digits
shown), so a line never reads "0.60 (target >= 0.60) MISSED".

Also the argument checks the benchmarks share. This module imports neither torch nor mujoco.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Iterable, Literal, Sequence

from depthnav.errors import DepthnavError

ARCHS = ("alexnet", "compact", "compact_small")


@dataclass(frozen=True)
class Target:
    """One measured figure and the limit it should meet, e.g. ``value >= 0.60``."""

    name: str
    value: float
    op: Literal["<=", ">="]
    limit: float
    unit: str = ""
    """Written right after the value and the limit as given, e.g. ``" %"`` or ``"x"``."""
    digits: int = 2
    """Decimals shown for the value and the limit; the check uses the value so rounded."""

    def __post_init__(self) -> None:
        assert self.op in ("<=", ">="), self.op

    @property
    def shown(self) -> float:
        """The value as the report prints it."""
        return float(f"{self.value:.{self.digits}f}")

    @property
    def met(self) -> bool:
        """Whether the printed value meets the limit (a value equal to the limit does)."""
        if self.op == ">=":
            return self.shown >= self.limit
        return self.shown <= self.limit

    def line(self) -> str:
        """``name: value (target op limit) ok`` or ``... MISSED``."""
        d = self.digits
        return (f"{self.name}: {self.value:.{d}f}{self.unit} (target {self.op} {self.limit:.{d}f}{self.unit}) "
                f"{'ok' if self.met else 'MISSED'}")


def missed(targets: Iterable[Target]) -> list[Target]:
    """The targets not met, in their order."""
    return [t for t in targets if not t.met]


def check(bench: str, targets: Sequence[Target]) -> str | None:
    """None when every target is met, else one line for stderr (without the ``error: `` prefix
    the CLI adds): ``bench NAME: N target(s) missed: first name, second name``."""
    failed = missed(targets)
    if not failed:
        return None
    return f"bench {bench}: {len(failed)} target(s) missed: {', '.join(t.name for t in failed)}"


def require_count(option: str, value: int, minimum: int = 1) -> None:
    """Raise a one-line :class:`DepthnavError` naming ``--option`` unless ``value >= minimum``."""
    if value < minimum:
        raise DepthnavError(f"--{option} must be >= {minimum}; got {value} (pass --{option} {minimum} or more)")


def require_arch(arch: str) -> None:
    """Raise a one-line :class:`DepthnavError` unless ``arch`` is one the benchmarks build."""
    if arch not in ARCHS:
        raise DepthnavError(f"--arch must be {', '.join(ARCHS[:-1])} or {ARCHS[-1]}; got {arch!r}")


def report_and_check(bench: str, report: str, targets: Sequence[Target], checking: bool) -> int:
    """A module benchmark's ending (``python -m ...bench_*``): print ``report``; with ``checking``
    (``--check``), name the missed ``targets`` on stderr and return 1; else 0."""
    print(report)
    problem = check(bench, targets) if checking else None
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 1
    return 0
