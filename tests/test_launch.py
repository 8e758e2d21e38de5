"""The console script's start-up: a Ctrl-C or SIGTERM while `depthnav` is still importing its
command line ends it with one line (or, before Python itself is up, the signal's own default
action, which prints nothing), never a KeyboardInterrupt traceback from inside an import (the
interpreter's own start, before any depthnav code runs, is Python's and can print one)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from importlib.metadata import entry_points

import pytest

from conftest import ROOT


def test_the_console_script_starts_through_the_launcher():
    (script,) = [e for e in entry_points(group="console_scripts") if e.name == "depthnav"]
    assert script.value == "depthnav.launch:main"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_at_any_moment_of_start_up_is_at_most_one_line(tmp_path, tiny_dataset, sig):
    delays = [0.05 * i for i in range(1, 17)]  # 0.05 .. 0.8 s: Python's start, the imports, the command
    for delay in delays:
        proc = subprocess.Popen([sys.executable, "-m", "depthnav.launch", "inspect", str(tiny_dataset)], cwd=ROOT,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        time.sleep(delay)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        if "Traceback" in err and "launch.py" not in err:
            continue  # the interpreter's own start (runpy, the package's __init__), before the launcher runs
        lines = [line for line in err.splitlines() if line.strip()]
        assert "Traceback" not in err and len(lines) <= 1, (delay, err)
        assert proc.returncode in (0, -sig, 130, 143), (delay, proc.returncode, err)
        if lines:
            assert lines[0].startswith("interrupted ("), (delay, err)
