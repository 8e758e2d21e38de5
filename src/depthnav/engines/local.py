"""Engines on this machine: in this process, or in a pool of spawned worker processes."""

from __future__ import annotations

import multiprocessing as mp
import signal
from typing import Any, Callable, Iterator

from depthnav.engines.base import Probe, Task

_WORKER: Callable[[Any], Any] | None = None
"""In a pool worker: the worker its task's factory built."""


def _init(factory: Callable[..., Callable[[Any], Any]], payload: tuple[Any, ...]) -> None:
    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the main process, which stops the pool
    _WORKER = factory(*payload)


def _call(item: Any) -> Any:
    assert _WORKER is not None, "the pool's initializer builds the worker"
    return _WORKER(item)


class InProcess:
    """Every item in this process, in order; each task's worker is built once and kept."""

    def __init__(self) -> None:
        self.workers: dict[str, Callable[[Any], Any]] = {}

    def map(self, task: Task, items: list[Any], ordered: bool = True) -> Iterator[Any]:
        if not items:
            return iter(())
        worker = task.local or self.workers.get(task.key)
        if worker is None:
            worker = self.workers[task.key] = task.factory(*task.payload)
        return map(worker, items)

    def check(self, probe: Probe) -> int:
        """Nothing to check: the worker is this process."""
        return 1

    def close(self) -> None:
        self.workers.clear()


class SpawnPool:
    """Up to ``workers`` spawned processes per map (EGL contexts do not survive fork), each
    building its worker once; every pool is terminated when the engine closes."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.pools: list[Any] = []

    def map(self, task: Task, items: list[Any], ordered: bool = True) -> Iterator[Any]:
        if not items:
            return iter(())
        pool = mp.get_context("spawn").Pool(min(self.workers, len(items)), initializer=_init,
                                            initargs=(task.factory, task.payload))
        self.pools.append(pool)
        return pool.imap(_call, items) if ordered else pool.imap_unordered(_call, items)

    def check(self, probe: Probe) -> int:
        """Nothing to check: the workers run this installation."""
        return self.workers

    def close(self) -> None:
        for pool in self.pools:
            pool.terminate()
        self.pools.clear()
