"""One map's worker processes: spawned, each fed through a pipe of its own, each watched.

``multiprocessing.Pool`` shares one task queue among its workers behind a lock that an idle
worker holds while it waits. A SIGTERM to the process group kills such a worker with the lock
held, and ``Pool.terminate()`` then waits for it for ever (a run that never ends after Ctrl-C or
SIGTERM); a worker killed alone (out of memory, say) is replaced and the item it had never comes
back (a map that never ends). A :class:`Crew` shares nothing between its workers: each has a
duplex pipe to the main process, holds at most :data:`DEPTH` items, and its sentinel is watched
beside its pipe. A worker that ends before the map is done raises :class:`WorkerLost` in the main
process (which keeps what was finished, as for an interrupt), and stopping the crew waits on no
lock that a dead process may hold.

Protocol on a worker's pipe: first the task (``factory, payload``, pickled), then one message
per item ``(index, item)``, answered by ``(index, True, result)`` or ``(index, False, (error,
traceback text))``; building the worker answers with index -1 when it fails; an empty message,
or the pipe's end, stops the worker.
"""

from __future__ import annotations

import os
import pickle
import signal
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any, Iterable, Iterator

from depthnav.engines.base import Task
from depthnav.engines.orphans import quiet_orphan
from depthnav.errors import WorkerLost

DEPTH = 2
"""Items handed to a worker ahead of its results: one to work on, one waiting, so a worker never
idles while the main process writes what the last one returned."""

STOP_WAIT_S = 2.0
"""How long a worker asked to stop (SIGTERM) may take before it is killed, seconds."""

OWN_SIGNAL_S = 0.5
"""How long the main process waits, on finding a worker killed by a stop signal (SIGTERM,
SIGINT, SIGHUP), for that signal to reach it too (a signal to the process group reaches the
processes one by one): then the run stops as interrupted, not as a lost worker, seconds."""

STOP_SIGNALS = frozenset({signal.SIGTERM, signal.SIGINT, signal.SIGHUP})

BUILD = -1
"""The index a worker answers with when building its worker failed."""


class RemoteTraceback(Exception):
    """The traceback of an error raised in a worker process, chained as the error's cause."""

    def __str__(self) -> str:
        return str(self.args[0])


def _failure(index: int, exc: BaseException) -> bytes:
    """The answer for an item (or the build, :data:`BUILD`) that raised ``exc``."""
    text = traceback.format_exc()
    try:
        return pickle.dumps((index, False, (exc, text)), protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:  # an error that does not pickle travels as its text
        return pickle.dumps((index, False, (RuntimeError(f"{type(exc).__name__}: {exc}"), text)))


def _answer(conn: Connection, message: bytes) -> None:
    try:
        conn.send_bytes(message)
    except OSError:  # the main process is gone
        os._exit(0)


def serve(conn: Connection) -> None:
    """A worker process's life: build the task's worker, then answer items until told to stop.

    Ctrl-C is the main process's to handle (it stops the crew); the worker ends silently once
    the main process is gone (:func:`~depthnav.engines.orphans.quiet_orphan`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    quiet_orphan()
    try:
        blob = conn.recv_bytes()
    except (EOFError, OSError):  # the main process stopped before it handed the task over
        os._exit(0)
    try:
        factory, payload = pickle.loads(blob)
        worker = factory(*payload)
    except Exception as exc:
        _answer(conn, _failure(BUILD, exc))
        return
    while True:
        try:
            message = conn.recv_bytes()
        except (EOFError, OSError):
            return
        if not message:
            return
        index, item = pickle.loads(message)
        try:
            reply = (index, True, worker(item))
            try:
                answer = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception as exc:  # a result that does not pickle is the item's error
                answer = _failure(index, exc)
        except Exception as exc:
            answer = _failure(index, exc)
        _answer(conn, answer)


def how_it_ended(exitcode: int | None) -> str:
    """"was killed by SIGKILL (out of memory?)", "exited with status 1", for the lost-worker line."""
    if exitcode is None:
        return "stopped answering"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"was killed by {name}" + (" (out of memory?)" if -exitcode == signal.SIGKILL else "")
    return f"exited with status {exitcode}"


@dataclass
class _Member:
    process: Any
    conn: Connection
    held: deque[int] = field(default_factory=deque)
    """The indices of the items handed to this worker and not yet answered, in order."""


class Crew:
    """The worker processes of one map. :meth:`start` spawns them (``ctx``: a spawn context),
    :meth:`results` maps items over them, :meth:`stop` ends them (safe to call at any time,
    and more than once)."""

    def __init__(self, ctx: Any, size: int) -> None:
        self.ctx, self.size = ctx, size
        self.members: list[_Member] = []
        self.blob = b""

    def start(self, task: Task) -> None:
        """Spawn the workers (each is handed the task once the results are first asked for, when
        all have started: no worker's start-up waits on another's, and Ctrl-C, which the caller
        may hold off while processes start, is not held off meanwhile)."""
        self.blob = pickle.dumps((task.factory, task.payload), protocol=pickle.HIGHEST_PROTOCOL)  # or fails here
        for _ in range(self.size):
            ours, theirs = self.ctx.Pipe(duplex=True)
            process = self.ctx.Process(target=serve, args=(theirs,), daemon=True, name="depthnav-worker")
            self.members.append(_Member(process, ours))
            process.start()
            theirs.close()

    def _brief(self) -> None:
        """Hand every worker the task (a worker reads it once its interpreter is up)."""
        for member in self.members:
            try:
                member.conn.send_bytes(self.blob)
            except OSError:  # it died at start: its sentinel says how
                pass

    def results(self, items: Iterable[Any], ordered: bool) -> Iterator[Any]:
        """The workers' results for ``items`` (read lazily, :data:`DEPTH` per worker ahead), in
        the items' order or as they come; a worker's error is raised here, with its traceback
        as the cause."""
        self._brief()
        source = enumerate(items)
        left = [True]  # whether ``source`` may hold more
        waiting: dict[int, Any] = {}
        following = 0
        live = list(self.members)
        for depth in range(1, DEPTH + 1):  # one item to each worker before a second to any
            for member in live:
                self._hand(member, source, left, depth)
        try:
            while any(m.held for m in live):
                for index, value in self._gather(live, source, left):
                    if not ordered:
                        yield value
                        continue
                    waiting[index] = value
                    while following in waiting:
                        yield waiting.pop(following)
                        following += 1
        finally:  # done, failed or interrupted: the workers are not needed any more
            self.stop()

    def _hand(self, member: _Member, source: Iterator[tuple[int, Any]], left: list[bool], depth: int = DEPTH) -> None:
        """Hand ``member`` items until it holds ``depth`` (or none are left)."""
        while left[0] and len(member.held) < depth:
            try:
                index, item = next(source)
            except StopIteration:
                left[0] = False
                return
            member.held.append(index)
            try:
                member.conn.send_bytes(pickle.dumps((index, item), protocol=pickle.HIGHEST_PROTOCOL))
            except OSError:  # it died: its sentinel says how, on the next wait
                return

    def _gather(self, live: list[_Member], source: Iterator[tuple[int, Any]],
                left: list[bool]) -> list[tuple[int, Any]]:
        """Wait for answers (or ends); return the ``(index, result)`` pairs that arrived."""
        by_handle = {m.conn: m for m in live} | {m.process.sentinel: m for m in live}
        arrived: list[tuple[int, Any]] = []
        ready = wait(list(by_handle))
        for handle in ready:
            member = by_handle[handle]
            if handle is member.conn:
                try:
                    index, ok, value = pickle.loads(member.conn.recv_bytes())
                except (EOFError, OSError):  # it died (mid-answer, perhaps)
                    self._ended(member, live, left)
                    continue
                if not ok:
                    error, text = value
                    raise error from RemoteTraceback(text)
                member.held.remove(index)
                arrived.append((index, value))
                self._hand(member, source, left)
            elif member in live and not member.conn.poll():  # ended, with nothing left to read
                self._ended(member, live, left)
        return arrived

    @staticmethod
    def _ended(member: _Member, live: list[_Member], left: list[bool]) -> None:
        """A worker has ended: a loss (raised) unless it held nothing and nothing is left."""
        member.process.join(STOP_WAIT_S)  # its pipes close a moment before it can be reaped
        if member in live:
            live.remove(member)
        if member.held or left[0]:
            if member.process.exitcode is not None and -member.process.exitcode in STOP_SIGNALS:
                for _ in range(int(OWN_SIGNAL_S / 0.02)):  # this process's handler runs between the sleeps
                    time.sleep(0.02)
            raise WorkerLost(f"worker process {member.process.pid} {how_it_ended(member.process.exitcode)}")

    def stop(self) -> None:
        """End every worker: SIGTERM, then SIGKILL after :data:`STOP_WAIT_S`; close the pipes."""
        for member in self.members:
            if member.process.pid is not None and member.process.exitcode is None:
                member.process.terminate()
        while self.members:  # each one dropped once it is gone: a stop cut short is finished by the next
            member = self.members[0]
            if member.process.pid is not None:
                member.process.join(STOP_WAIT_S)
                if member.process.exitcode is None:
                    member.process.kill()
                    member.process.join()
            member.conn.close()
            self.members.pop(0)
