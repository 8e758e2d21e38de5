"""Engines on this machine: in this process, or in a pool of spawned worker processes.

A pool worker whose parent is gone (killed with SIGKILL, say) ends at once and prints nothing
(:func:`quiet_orphan`): a thread waits on the parent and exits the worker when it dies, and a
result the worker can no longer deliver ends it as the write fails (SIGPIPE keeps its default
action there), never with a BrokenPipeError traceback. The workers' stderr is a pipe that the
parent copies to its own (:class:`_Relay`), so whatever a worker writes once the parent is gone
(before any depthnav code runs in it, too) reaches no one. What a spawned worker reads before its
initializer runs is kept to a few hundred bytes: the task's factory and payload (the trajectory
family alone can be 100 kB) come afterwards through a pipe of their own (:class:`_Handout`), so
the parent never waits on one worker's imports before it starts the next. The resource tracker
the pool's locks start says nothing about the locks a killed parent leaves behind (it still
removes them).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import signal
import sys
import threading
import time
from contextlib import contextmanager
from multiprocessing import resource_tracker
from types import TracebackType
from typing import Any, Callable, Collection, Iterator

from depthnav.engines.base import Probe, Task

_WORKER: Callable[[Any], Any] | None = None
"""In a pool worker: the worker its task's factory built."""

_TRACKER_QUIET = "ignore:resource_tracker:UserWarning"
"""The warnings filter the resource tracker starts with: its note about the locks of a parent
that was killed is noise (it removes them all the same)."""

PARENT_POLL_S = 0.2
"""How often a forked worker (a DataLoader's) looks whether its parent is still there, seconds."""


def _exit_quietly(exc_type: type[BaseException], exc: BaseException, tb: TracebackType | None) -> None:
    """The excepthook of a worker: a peer that went away mid-request (the main process, which
    is stopping or gone: multiprocessing's resource sharer then fails to hand over a file
    descriptor) is no news; anything else is printed as Python would."""
    if issubclass(exc_type, (EOFError, ConnectionError)):
        return
    sys.__excepthook__(exc_type, exc, tb)


def _watch_sentinel(parent: Any) -> None:
    parent.join()  # returns when the parent's end of the sentinel pipe closes: it died
    os._exit(0)


def _watch_ppid(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(0)


def quiet_orphan(forked: bool = False) -> None:
    """Make this worker process end silently once its parent is gone: a daemon thread exits it
    (within :data:`PARENT_POLL_S` for a ``forked`` worker, at once for a spawned one, whose
    parent's sentinel is its alone), a write to a pipe the parent no longer reads ends it
    (SIGPIPE's default action, as for any Unix child) and a request the parent dropped is not
    printed. Called first thing in every pool worker and DataLoader worker."""
    if hasattr(signal, "SIGPIPE"):
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    sys.excepthook = _exit_quietly
    parent = mp.parent_process()
    if forked or parent is None:  # a forked sibling holds the sentinel's other end too
        watch, args = _watch_ppid, (parent.pid if parent is not None and parent.pid else os.getppid(),)
    else:
        watch, args = _watch_sentinel, (parent,)
    threading.Thread(target=watch, args=args, name="depthnav-parent-watch", daemon=True).start()


def _init(source: Any, lock: Any) -> None:
    """A pool worker's initializer: quiet as an orphan, read the task's factory and payload
    from the handout pipe and build the worker (``source``: its reading end; ``lock``: one
    worker reads at a time)."""
    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the main process, which stops the pool
    quiet_orphan()
    try:
        with lock:
            blob = source.recv_bytes()
    except (EOFError, OSError):  # the parent died before it had handed the task over
        os._exit(0)
    source.close()
    factory, payload = pickle.loads(blob)
    _WORKER = factory(*payload)


def _call(item: Any) -> Any:
    assert _WORKER is not None, "the pool's initializer builds the worker"
    return _WORKER(item)


class _Handout:
    """A task's factory and payload, pickled once, handed to each worker of a pool through a
    pipe: a thread writes one copy after another while the workers read one each, and stops
    when the pipe is closed."""

    def __init__(self, ctx: Any, task: Task) -> None:
        blob = pickle.dumps((task.factory, task.payload), protocol=pickle.HIGHEST_PROTOCOL)  # fails here, if at all
        self.reader, self._writer = ctx.Pipe(duplex=False)
        self.lock = ctx.Lock()
        self._thread = threading.Thread(target=self._feed, args=(blob,), name="depthnav-handout", daemon=True)
        self._thread.start()

    def _feed(self, blob: bytes) -> None:
        try:
            while True:
                self._writer.send_bytes(blob)
        except OSError:  # every reading end is closed: the pool is done
            pass

    def close(self) -> None:
        """Close the reading end (after the pool's workers are gone) and so end the writer."""
        self.reader.close()
        self._thread.join(timeout=1.0)
        if not self._thread.is_alive():
            self._writer.close()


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
        except OSError:  # this process's own stderr is gone: drop the rest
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
    building its worker once; every pool is terminated when the engine closes."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.pools: list[Any] = []
        self.handouts: list[_Handout] = []
        self.relays: list[_Relay] = []

    def map(self, task: Task, items: Collection[Any], ordered: bool = True) -> Iterator[Any]:
        if not items:
            return iter(())
        ctx = mp.get_context("spawn")
        _quiet_tracker()
        handout = _Handout(ctx, task)
        self.handouts.append(handout)
        relay = _Relay()
        self.relays.append(relay)
        main = threading.current_thread() is threading.main_thread()
        ignored = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None  # inherited through exec: a
        try:  # Ctrl-C to the group while a worker's interpreter starts cannot print a traceback from its imports
            with relay.as_stderr():
                pool = ctx.Pool(min(self.workers, len(items)), initializer=_init, initargs=(handout.reader, handout.lock))
        finally:
            if main:
                signal.signal(signal.SIGINT, ignored)
        self.pools.append(pool)
        return pool.imap(_call, items) if ordered else pool.imap_unordered(_call, items)

    def check(self, probe: Probe) -> int:
        """Nothing to check: the workers run this installation."""
        return self.workers

    def close(self) -> None:
        for pool in self.pools:
            pool.terminate()
        for handout in self.handouts:
            handout.close()
        for relay in self.relays:
            relay.close()
        self.pools.clear()
        self.handouts.clear()
        self.relays.clear()
