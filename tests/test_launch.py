"""The console script's start-up: a Ctrl-C or SIGTERM while `depthnav` is still importing its
command line ends it with one line (or, before Python itself is up, the signal's own default
action, which prints nothing), never a KeyboardInterrupt traceback from inside an import (the
interpreter's own start, before any depthnav code runs, is Python's and can print one)."""

from __future__ import annotations

import ast
import signal
import subprocess
import sys
import time
from importlib.metadata import entry_points
from pathlib import Path

import pytest

import depthnav.launch
from conftest import ROOT


def test_the_console_script_starts_through_the_launcher():
    (script,) = [e for e in entry_points(group="console_scripts") if e.name == "depthnav"]
    assert script.value == "depthnav.launch:main"


def test_the_launcher_imports_only_what_the_interpreter_loaded_at_its_own_start():
    # an import that runs Python code before the handlers are set is a window in which a Ctrl-C raises
    # a KeyboardInterrupt traceback from inside the launcher (`import signal` ran enum's code; CI's
    # start-up test below met it at 0.05 s)
    tree = ast.parse(Path(depthnav.launch.__file__).read_text())
    imported = {alias.name for node in tree.body if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module for node in tree.body if isinstance(node, ast.ImportFrom)}
    at_start = subprocess.run([sys.executable, "-c", "import sys; print(*sys.modules)"], capture_output=True,
                              text=True, check=True).stdout.split()
    assert "_signal" in imported and imported <= set(at_start), imported - set(at_start)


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


def _wrapped(where: Path, body: str, after: str = "") -> subprocess.CompletedProcess:
    """``body`` as a command under the CLI's error handling (cli_errors.user_errors) in a fresh
    interpreter, run as ``python -m`` runs depthnav.launch (a module in ``where``), then ``after``
    (once the command is over), then the interpreter's own shut-down."""
    script = ("import ctypes, os, signal, sys, time\n"
              "from depthnav.cli_errors import user_errors\n"
              "@user_errors\n"
              "def command():\n"
              + "".join(f"    {line}\n" for line in body.splitlines()) +
              "try:\n    command()\n    code = 0\nexcept BaseException as exc:\n    code = getattr(exc, 'exit_code', 1)\n"
              f"{after}\nsys.exit(code)\n")
    (where / "wrapped_command.py").write_text(script)
    return subprocess.run([sys.executable, "-m", "wrapped_command"], cwd=where, capture_output=True, text=True,
                          timeout=60)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_after_the_command_is_over_leaves_its_exit_status(tmp_path, sig):
    late = f"os.kill(os.getpid(), {int(sig)}); time.sleep(0.2)"  # as the interpreter winds down
    done = _wrapped(tmp_path, "print('done', flush=True)", late)
    assert (done.returncode, done.stdout, done.stderr) == (0, "done\n", "")
    refused = _wrapped(tmp_path, "from depthnav.errors import DepthnavError\nraise DepthnavError('bad input')", late)
    assert (refused.returncode, refused.stderr) == (2, "error: bad input\n")


def test_a_ctrl_c_inside_an_extensions_embedded_python_still_exits_130(tmp_path):
    # pybind11 modules (PyTorch's) run Python snippets through PyRun_String while they load; a Ctrl-C
    # landing in one is marked unhandled by CPython, which then killed the process by SIGINT (-2) after
    # the interrupt line, though that line says the interrupt was handled
    r = _wrapped(tmp_path, "run = ctypes.pythonapi.PyRun_String\n"
                 "run.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.py_object, ctypes.py_object]\n"
                 "run.restype = ctypes.py_object\n"
                 "run(b'raise KeyboardInterrupt', 257, {}, {})")
    assert (r.returncode, r.stderr) == (130, "interrupted (Ctrl-C): stopped; no output was left half-written\n")


def test_the_closing_line_never_trails_an_open_progress_bar(tmp_path):
    # a signal or error landing between a stage's progress bar and its try left the bar open, and
    # the one line was written straight after the bar's text, inside its line
    r = _wrapped(tmp_path, "from tqdm import tqdm\nbar = tqdm(total=10, desc='work')\nbar.update(1)\n"
                 "from depthnav.errors import DepthnavError\nraise DepthnavError('bad input')")
    assert r.returncode == 2
    lines = r.stderr.replace("\r", "\n").splitlines()
    assert "error: bad input" in lines, r.stderr
    assert all("%|" not in line for line in lines[lines.index("error: bad input"):]), r.stderr
