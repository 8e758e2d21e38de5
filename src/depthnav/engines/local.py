"""Engines on this machine: in this process, or in spawned worker processes (a
:class:`~depthnav.engines.crew.Crew` per map).

A worker whose parent is gone (killed with SIGKILL, say) ends at once and prints nothing
(:func:`~depthnav.engines.orphans.quiet_orphan`): a thread waits on the parent and exits the worker when it dies, and a
result the worker can no longer deliver ends it as the write fails (SIGPIPE keeps its default
action there), never with a BrokenPipeError traceback. The workers' stderr is a pipe that the
parent copies to its own (:class:`_Relay`), so whatever a worker writes once the parent is gone
(before any depthnav code runs in it, too) reaches no one, and a reader of the parent's stderr
that quits (``| head``) never leaves a worker blocked on a full pipe. The resource tracker that
spawning starts says nothing about what a killed parent leaves behind (it still cleans up).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
from contextlib import contextmanager
from multiprocessing import resource_tracker
from typing import Any, Callable, Collection, Iterator

from depthnav.engines.base import Probe, Task
from depthnav.engines.crew import Crew

_TRACKER_QUIET = "ignore:resource_tracker:UserWarning"
"""The warnings filter the resource tracker starts with: its note about the locks of a parent
that was killed is noise (it removes them all the same)."""


class _Relay:
    """The stderr of a pool's workers: a pipe whose only reader is a thread of this process,
    copying what arrives to this process's stderr. Once this process is gone nothing reads it,
    so a worker's last words (a traceback from multiprocessing's own start-up code, say) go
    nowhere instead of onto the terminal."""

    def __init__(self) -> None:
        self._read, self._write = os.pipe()
        self._thread = threading.Thread(target=self._copy, name="depthnav-worker-stderr", daemon=True)
        self._thread.start()

    def _copy(self) -> None:
        try:
            while chunk := os.read(self._read, 65536):
                while chunk:
                    chunk = chunk[os.write(2, chunk):]
        except OSError:  # this process's own stderr is gone (a reader that quit): drop the rest, still reading
            while os.read(self._read, 65536):  # so a worker writing to it never blocks on a full pipe
                pass

    @contextmanager
    def as_stderr(self) -> Iterator[None]:
        """Make the pipe file descriptor 2 while the block starts processes (which inherit it)."""
        if sys.stderr is not None:
            sys.stderr.flush()
        try:
            saved = os.dup(2)
        except OSError:  # this process has no stderr: it keeps none (the null device) afterwards
            saved = os.open(os.devnull, os.O_WRONLY)
        os.dup2(self._write, 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)

    def close(self) -> None:
        """Stop relaying once the workers are gone (the copy ends at the pipe's end)."""
        os.close(self._write)
        self._thread.join(timeout=1.0)
        if not self._thread.is_alive():
            os.close(self._read)


def _quiet_tracker() -> None:
    """Start multiprocessing's resource tracker, if it is not running yet, with
    :data:`_TRACKER_QUIET` (it inherits the environment)."""
    saved = os.environ.get("PYTHONWARNINGS")
    os.environ["PYTHONWARNINGS"] = f"{saved},{_TRACKER_QUIET}" if saved else _TRACKER_QUIET
    try:
        resource_tracker.ensure_running()
    finally:
        if saved is None:
            del os.environ["PYTHONWARNINGS"]
        else:
            os.environ["PYTHONWARNINGS"] = saved


@contextmanager
def signals_held_while_spawning() -> Iterator[None]:
    """Start processes with Ctrl-C ignored and SIGTERM put off (off the main thread, where
    signals cannot be set, it does nothing). The ignored Ctrl-C is inherited through exec, so a
    Ctrl-C to the group while a worker's interpreter starts cannot print a traceback from its
    imports. A SIGTERM is noted and raised again once the block is done: one that cut a start
    short left the new worker a truncated start-up message (a traceback from multiprocessing's
    spawn code) and this process's stderr still on the relay pipe, where its one line was lost."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    noted: list[int] = []
    ignored = signal.signal(signal.SIGINT, signal.SIG_IGN)
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: noted.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)
        signal.signal(signal.SIGINT, signal.SIG_DFL if ignored is None else ignored)
        if noted:
            signal.raise_signal(signal.SIGTERM)


class InProcess:
    """Every item in this process, in order; each task's worker is built once and kept."""

    def __init__(self) -> None:
        self.workers: dict[str, Callable[[Any], Any]] = {}

    def map(self, task: Task, items: Collection[Any], ordered: bool = True) -> Iterator[Any]:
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
    building its worker once (:class:`~depthnav.engines.crew.Crew`); every map's workers end
    when its results are all in, and when the engine closes."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.crews: list[Crew] = []
        self.relays: list[_Relay] = []

    def map(self, task: Task, items: Collection[Any], ordered: bool = True) -> Iterator[Any]:
        if not items:
            return iter(())
        _quiet_tracker()
        relay = _Relay()
        self.relays.append(relay)
        crew = Crew(mp.get_context("spawn"), min(self.workers, len(items)))
        self.crews.append(crew)
        with signals_held_while_spawning():
            with relay.as_stderr():
                crew.start(task)
        return crew.results(items, ordered)

    def check(self, probe: Probe) -> int:
        """Nothing to check: the workers run this installation."""
        return self.workers

    def close(self) -> None:
        while self.crews:
            self.crews[-1].stop()
            self.crews.pop()
        while self.relays:
            self.relays[-1].close()
            self.relays.pop()
