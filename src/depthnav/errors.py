"""The user-facing error type.

A :class:`DepthnavError` is a problem with what the user asked for (a config value, a file, a
path). Its message is one line that names the problem and the fix; the CLI prints it without a
traceback and exits non-zero. Internal invariants use ``assert`` instead.
"""

from __future__ import annotations

import errno
import os
import re
import signal
import threading
from contextlib import contextmanager
from typing import Callable, Iterator


class DepthnavError(Exception):
    """A user error whose message is a single line naming the problem and the remedy."""


class ConfigError(DepthnavError):
    """An unknown config key or an invalid config value; the message names the key."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main process like Ctrl-C so every stage cleans up the same way."""


class WorkerLost(KeyboardInterrupt):
    """A worker process ended before its work was done (killed for memory, say): raised in the
    main process like an interrupt, so every stage keeps what was finished and says how to go on.
    The message says which worker and how it ended."""


class Interrupted(DepthnavError):
    """A run stopped by Ctrl-C or SIGTERM; the message says what was kept and how to go on."""

    def __init__(self, message: str, signal_name: str = "Ctrl-C") -> None:
        super().__init__(message)
        self.signal_name = signal_name


def hold_interrupts() -> Callable[[], None]:
    """Ignore further Ctrl-C until the returned function is called: used while an interrupt is
    being handled, so a second Ctrl-C cannot cut short the line that says what was kept. Off the
    main thread (where signals cannot be set) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    return lambda: signal.signal(signal.SIGINT, previous)


@contextmanager
def interrupts_held() -> Iterator[None]:
    """Ignore Ctrl-C inside the block (and restore the handler after it): a stage wraps its
    interrupt handling in it so a second Ctrl-C cannot cut short the line about what was kept."""
    release = hold_interrupts()
    try:
        yield
    finally:
        release()


def interrupt_behind(exc: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C or SIGTERM that ``exc`` was raised while handling, if any: an interrupt that
    lands inside library clean-up (a zip file being closed, say) can surface as another error."""
    seen: set[int] = set()
    node: BaseException | None = exc
    while node is not None and id(node) not in seen:
        if isinstance(node, KeyboardInterrupt):
            return node
        seen.add(id(node))
        node = node.__cause__ or node.__context__
    return None


def interrupted_behind(exc: BaseException) -> Interrupted | None:
    """The stage's :class:`Interrupted` (its line about what was kept) that ``exc`` was raised
    while unwinding, if any: a second Ctrl-C landing in the clean-up after the stage has said
    what it kept (closing its engine or its lock) must not replace that line."""
    seen: set[int] = set()
    node: BaseException | None = exc.__context__
    while node is not None and id(node) not in seen:
        if isinstance(node, Interrupted):
            return node
        seen.add(id(node))
        node = node.__cause__ or node.__context__
    return None


def signal_name(exc: KeyboardInterrupt) -> str:
    """"SIGTERM", "Ctrl-C" or what happened to a lost worker, for the interrupt messages."""
    if isinstance(exc, WorkerLost):
        return str(exc)
    return "SIGTERM" if isinstance(exc, Terminated) else "Ctrl-C"


def interrupt_exit(name: str) -> int:
    """The exit status for an interrupt line headed ``name``: 130 for Ctrl-C, 143 for SIGTERM
    (the shells' 128 + signal), 1 for a lost worker."""
    return {"Ctrl-C": 130, "SIGTERM": 143}.get(name, 1)


_OPENED: list[str] = []


def opening(path: object) -> None:
    """Note the data or model file about to be read, so an error that names no file (HDF5's read
    errors do not) can still say which one."""
    _OPENED.append(str(path))
    del _OPENED[:-1]


def last_opened() -> str | None:
    """The file last noted by :func:`opening`, or None."""
    return _OPENED[-1] if _OPENED else None


def os_error_line(exc: OSError, fallback: str | None = None) -> str:
    """One line for an operating-system error: what failed, on which file (``fallback`` when the
    error names none), and the remedy."""
    text = str(exc)
    code = exc.errno
    if code is None:  # HDF5 reports the errno inside its message
        found = re.search(r"errno = (\d+)", text)
        code = int(found.group(1)) if found else None
    if code is not None:
        what = os.strerror(code)
    else:
        what = (exc.strerror or text.splitlines()[0] if text else type(exc).__name__)[:160]
    name = exc.filename
    if name is None:
        found = re.search(r"filename = '([^']*)'", text)
        name = found.group(1) if found else None
    if name is None and fallback is not None:
        name = fallback
    where = f" on {name}" if name else ""
    remedy = {errno.ENOSPC: "free some space or choose another output", errno.EDQUOT: "free some space",
              errno.EACCES: "check the permissions or choose another path",
              errno.EROFS: "choose a writable path"}.get(code if code is not None else -1, "check the file and retry")
    if "filter returned failure" in text or "inflate" in text.lower():
        remedy = "the file is damaged (a compressed chunk cannot be decoded); regenerate or re-copy it"
    return f"{what}{where}; {remedy}"
