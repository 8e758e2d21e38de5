"""The `depthnav` console script's entry point: Ctrl-C or SIGTERM while the command line is
still loading (typer, the config layer: about half a second before a command's own handlers
in :mod:`depthnav.cli_errors` take over) end it with one line and nothing written, rather than
a KeyboardInterrupt traceback from inside an import or a silent kill.

The launcher imports nothing the interpreter has not loaded already (``_signal``, the C half
of :mod:`signal`, and ``os`` are there from Python's own start; so no ``__future__`` import,
which is a real import too): importing :mod:`signal` itself runs Python code (enum's), and a
Ctrl-C landing in it raised a traceback before the handlers were set.

Only the console script (and ``python -m depthnav.launch``) come through here; importing
:mod:`depthnav.cli` as a library changes no signal handler.
"""

import _signal
import os


def _stopped(signum: int, frame: object) -> None:
    name = "Ctrl-C" if signum == _signal.SIGINT else "SIGTERM"
    os.write(2, f"interrupted ({name}): stopped while starting; nothing was written\n".encode())
    os._exit(130 if signum == _signal.SIGINT else 143)


def main() -> None:
    """Load the command line with the start-up handlers set, then run it; a command puts
    Python's own Ctrl-C handling back and sets its SIGTERM handler as it starts
    (:func:`depthnav.cli_errors.user_errors`). A Ctrl-C the shell ignores (a background job)
    stays ignored."""
    if _signal.getsignal(_signal.SIGINT) is not _signal.SIG_IGN:
        _signal.signal(_signal.SIGINT, _stopped)
    _signal.signal(_signal.SIGTERM, _stopped)
    from depthnav.cli import main as run_cli

    run_cli()


if __name__ == "__main__":
    main()
