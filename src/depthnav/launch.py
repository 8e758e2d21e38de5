"""The `depthnav` console script's entry point: Ctrl-C or SIGTERM while the command line is
still loading (typer, the config layer: about half a second before a command's own handlers
in :mod:`depthnav.cli_errors` take over) end it with one line and nothing written, rather than
a KeyboardInterrupt traceback from inside an import or a silent kill.

Only the console script (and ``python -m depthnav.launch``) come through here; importing
:mod:`depthnav.cli` as a library changes no signal handler.
"""

from __future__ import annotations

import os
import signal
from types import FrameType


def _stopped(signum: int, frame: FrameType | None) -> None:
    name = "Ctrl-C" if signum == signal.SIGINT else "SIGTERM"
    os.write(2, f"interrupted ({name}): stopped while starting; nothing was written\n".encode())
    os._exit(130 if signum == signal.SIGINT else 143)


def main() -> None:
    """Load the command line with the start-up handlers set, then run it; a command puts
    Python's own Ctrl-C handling back and sets its SIGTERM handler as it starts
    (:func:`depthnav.cli_errors.user_errors`). A Ctrl-C the shell ignores (a background job)
    stays ignored."""
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, _stopped)
    signal.signal(signal.SIGTERM, _stopped)
    from depthnav.cli import main as run_cli

    run_cli()


if __name__ == "__main__":
    main()
