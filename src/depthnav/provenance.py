"""Provenance recorded in every artifact: package and library versions, the random streams' version,
git commit, host."""

from __future__ import annotations

import datetime
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

import depthnav
from depthnav.rng import STREAMS_VERSION


def git_commit() -> str:
    """The commit of the depthnav source tree ("+dirty" when it has local changes), or "unknown"."""
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                                text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + ("+dirty" if dirty else "")


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def provenance(**extra: Any) -> dict[str, Any]:
    """A JSON-ready dict of versions, commit, time and host, plus ``extra`` (e.g. the seed)."""
    record: dict[str, Any] = {
        "package": "depthnav",
        "version": depthnav.__version__,
        "git_commit": git_commit(),
        "python": sys.version.split()[0],
        "numpy": _version("numpy"),
        "numba": _version("numba"),
        "mujoco": _version("mujoco"),
        "h5py": _version("h5py"),
        "random_streams": STREAMS_VERSION,
        "platform": platform.platform(),
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
    record.update(extra)
    return record
