"""Worker processes that end silently once their parent is gone.

A worker whose parent was killed (SIGKILL, say) must not print: a thread waits on the parent and
exits the worker when it dies, a result the worker can no longer deliver ends it as the write
fails (SIGPIPE keeps its default action there), and a request the parent dropped is not printed
as a traceback. Used by the spawned workers of :mod:`depthnav.engines.crew` and by DataLoader
workers (forked).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from types import TracebackType
from typing import Any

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
