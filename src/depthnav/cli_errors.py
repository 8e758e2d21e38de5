"""How the command line ends when something goes wrong: every error one line, never a traceback.

:func:`user_errors` wraps each command: a DepthnavError becomes ``error: ...`` and exit 2; Ctrl-C
and SIGTERM the stage's own line about what was kept (exit 130 and 143); an OS error one line
naming the file; a missing optional package (PyTorch for the learning stages, on the light
install) one line naming the extra that brings it. :func:`run_app` runs the typer app so that its
usage errors (a wrong option or value type) are one line too.
"""

from __future__ import annotations

import ctypes
import functools
import importlib
import os
import signal
import sys
import threading
from typing import Any, Callable

import typer

from depthnav.errors import (DepthnavError, Interrupted, Terminated, hold_interrupts, interrupt_behind, interrupt_exit,
                             interrupted_behind, last_opened, os_error_line, signal_name)

EXTRAS = {"torch": ("PyTorch", "learn"), "torchvision": ("PyTorch", "learn"),
          "tensorboard": ("TensorBoard", "learn")}
"""Optional packages a command may need: the top-level module -> (what to name, the extra)."""


def _terminate(signum: int, frame: Any) -> None:
    """SIGTERM: the run stops. Children the same signal ended (DataLoader workers, when the
    whole process group got it) are then expected, so torch's SIGCHLD check, which would raise
    "worker killed by signal" in the middle of the clean-up, is replaced first by a handler
    that does nothing (not SIG_DFL: a SIGCHLD already caught would be reported as "ignored due
    to race condition")."""
    if hasattr(signal, "SIGCHLD"):
        signal.signal(signal.SIGCHLD, _child_exited)
    raise Terminated()


def _child_exited(signum: int, frame: Any) -> None:
    """SIGCHLD while a run stops: its children are waited for by whoever started them."""


def _redeliver(unraisable: Any) -> None:
    """A signal whose exception Python had to swallow (it arrived inside a weakref callback or a
    __del__, so it "is ignored") is raised again at the next safe point instead of being lost
    with a traceback; anything else is reported as Python would."""
    exc = unraisable.exc_value
    if isinstance(exc, KeyboardInterrupt) and _REDELIVERED[0] < 3:
        # Sent again from another thread a moment later, so it lands in ordinary code, not in the
        # clean-up that swallowed it; at most three times, so it can never loop.
        _REDELIVERED[0] += 1
        sig = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
        timer = threading.Timer(0.05, os.kill, (os.getpid(), sig))
        timer.daemon = True
        timer.start()
        return
    if isinstance(exc, KeyboardInterrupt):
        return
    sys.__unraisablehook__(unraisable)


_REDELIVERED = [0]


def _quiet_cleanup() -> None:
    """After an interrupt, objects the signal caught half-built (a progress bar, say) are freed as
    the process ends; their __del__ errors are noise, not news, so they are not printed."""
    sys.unraisablehook = lambda _: None


def missing_package_line(exc: ModuleNotFoundError, command: str) -> str | None:
    """The one line for a command that needs an optional package that is not installed (``exc``
    names it), or None when the missing module is none of :data:`EXTRAS`."""
    top = (exc.name or "").split(".")[0]
    if top not in EXTRAS:
        return None
    what, extra = EXTRAS[top]
    return f"depthnav {command} needs {what} ({top} is not installed): pip install 'depthnav[{extra}]'"


def _settled() -> None:
    """The command is over (done, refused or stopped) and has said so: Ctrl-C and SIGTERM are
    ignored from here on, so a late one (while the interpreter shuts down, which for PyTorch's
    modules takes a while) cannot turn the exit status into a kill by that signal."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


def _handled_interrupt() -> None:
    """A Ctrl-C that lands in Python code an extension runs while it loads (pybind11 runs some)
    is marked unhandled by CPython 3.11, which then ends the process by SIGINT after our line,
    whatever exit status we chose; this one was handled, so the mark is cleared (where the
    interpreter exposes it)."""
    try:
        ctypes.c_int.in_dll(ctypes.pythonapi, "_Py_UnhandledKeyboardInterrupt").value = 0
    except (ValueError, AttributeError, OSError):
        pass


def say(line: str) -> None:
    """Write a command's one closing line to stderr, on a line of its own: a progress bar the
    signal or error left open (one made just before its stage's ``try``) is closed first, so
    the line never trails the bar's text."""
    tqdm = sys.modules.get("tqdm")
    for bar in list(getattr(getattr(tqdm, "tqdm", None), "_instances", ())):
        try:
            bar.close()
        except Exception:  # a bar half-built when the signal came: it prints nothing more
            pass
    typer.echo(line, err=True)


def _interrupted(name: str, code: int, line: str) -> typer.Exit:
    """Print the interrupt's line and return the exit to raise (130 Ctrl-C, 143 SIGTERM)."""
    hold_interrupts()
    _handled_interrupt()
    _quiet_cleanup()
    say(f"interrupted ({name}): {line}")
    return typer.Exit(code)


def user_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn DepthnavError into one line on stderr and exit 2; Ctrl-C and SIGTERM into the stage's
    own line about what was kept (exit 130 and 143); an unexpected OS error (a full disk, a file
    that cannot be read) into one line naming the file; a missing PyTorch into one line naming
    the extra to install. The command's name comes from the function's (``bench_train``: "bench
    train")."""
    command = fn.__name__.replace("_", " ")
    stopped = "stopped; no output was left half-written"

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:  # the launcher's start-up handler ends here
            signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, _terminate)
        sys.unraisablehook = _redeliver
        try:
            return fn(*args, **kwargs)
        except Interrupted as exc:
            raise _interrupted(exc.signal_name, interrupt_exit(exc.signal_name), str(exc)) from None
        except DepthnavError as exc:
            say(f"error: {exc}")
            raise typer.Exit(2) from None
        except KeyboardInterrupt as exc:
            said = interrupted_behind(exc)  # a second Ctrl-C cut into the clean-up after the stage's line
            if said is not None:
                raise _interrupted(said.signal_name, interrupt_exit(said.signal_name), str(said)) from None
            raise _interrupted(signal_name(exc), interrupt_exit(signal_name(exc)), stopped) from None
        except Exception as exc:
            behind = interrupt_behind(exc)
            if behind is not None:  # the interrupt surfaced as another error from a clean-up it hit
                raise _interrupted(signal_name(behind), interrupt_exit(signal_name(behind)), stopped) from None
            line = _error_line(exc, command)
            if line is None:
                raise
            say(f"error: {line}")
            raise typer.Exit(2) from None
        finally:  # done and printed: a late Ctrl-C or SIGTERM must not make a finished run look failed
            _settled()

    return wrapper


def _error_line(exc: Exception, command: str) -> str | None:
    """The one line for an unexpected error that is still the user's to fix (an OS error, too
    little memory, a missing optional package), or None for a bug, which keeps its traceback."""
    if isinstance(exc, ModuleNotFoundError):
        return missing_package_line(exc, command)
    if isinstance(exc, OSError):
        return os_error_line(exc, last_opened())
    if isinstance(exc, MemoryError):
        return ("not enough memory for this run; lower its sizes (samples, batch size, angles, poses, "
                "candidates)")
    return None


def _usage_errors() -> tuple[type[Exception], ...]:
    """typer's usage-error classes: typer 0.2x vendors its own click; an installed click (dask
    brings one) is another class of the same name."""
    found = []
    for module in ("typer._click.exceptions", "click.exceptions"):
        try:
            found.append(importlib.import_module(module).UsageError)
        except ImportError:
            pass
    return tuple(found)


def run_app(app: typer.Typer) -> None:
    """Run ``app`` as the console entry point and exit with its code: typer's usage errors (a
    wrong option or value type) become one line naming the problem and where to look, like every
    other error (exit 2)."""
    try:
        code = app(standalone_mode=False)
    except _usage_errors() as exc:
        message = exc.format_message()
        if message:
            names, ctx = [], exc.ctx
            while ctx is not None and ctx.parent is not None:  # the root's name is the program's
                names.insert(0, ctx.info_name or "")
                ctx = ctx.parent
            typer.echo(f"error: {message} (see {' '.join(['depthnav', *names, '--help'])})", err=True)
        raise SystemExit(2) from None
    raise SystemExit(code if isinstance(code, int) else 0)
