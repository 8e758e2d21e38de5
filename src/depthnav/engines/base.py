"""The engine interface: the task a stage hands over, the probe its dask workers must pass."""

from __future__ import annotations

import hashlib
import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Collection, Iterator, Protocol

from depthnav.errors import DepthnavError

MAX_WORKERS = 4 * (os.cpu_count() or 1)
"""More worker processes than this only oversubscribe the cores."""


@dataclass(frozen=True)
class Task:
    """A stage's work: ``factory(*payload)`` builds one process's worker, a callable item -> result.

    ``factory`` must be a module-level function (workers import it by name) and ``payload``
    picklable. ``local``, when given, is a worker the stage already built in this process (the
    in-process engine uses it instead of building another)."""

    factory: Callable[..., Callable[[Any], Any]]
    payload: tuple[Any, ...]
    local: Callable[[Any], Any] | None = field(default=None, compare=False)

    @property
    def key(self) -> str:
        """What identifies the task's workers: its factory and a digest of its payload."""
        digest = hashlib.sha256(pickle.dumps(self.payload)).hexdigest()[:16]
        return f"{self.factory.__module__}.{self.factory.__qualname__}:{digest}"


@dataclass(frozen=True)
class Probe:
    """What every dask worker must read as the client does: ``function(*args)`` (a digest of its
    reading of the stage's config), with the paths it must be able to write and read."""

    function: Callable[..., str]
    args: tuple[Any, ...]
    writes: Path | None = None
    reads: tuple[Path, ...] = ()


class Engine(Protocol):
    """Runs a task's items: in order (``ordered``) or as they finish."""

    def map(self, task: Task, items: Collection[Any], ordered: bool = True) -> Iterator[Any]:
        """``task`` over ``items`` (any sized iterable, iterated once, lazily where it can be)."""
        ...

    def check(self, probe: Probe) -> int:
        """Refuse, in one line, workers that would not run the task as this process would;
        returns how many workers there are."""
        ...

    def close(self) -> None: ...


def check_worker_count(workers: int) -> None:
    """Refuse a worker count outside 1..MAX_WORKERS in one line."""
    if not 1 <= workers <= MAX_WORKERS:
        raise DepthnavError(f"--workers must be in 1..{MAX_WORKERS}; got {workers}")
