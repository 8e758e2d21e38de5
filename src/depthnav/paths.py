"""Checks on output paths, made before any work so a bad path fails fast with one line."""

from __future__ import annotations

import os
from pathlib import Path

from depthnav.errors import DepthnavError


def require_writable(path: Path, option: str) -> None:
    """Raise unless ``path`` can be created or replaced (its directory exists and is writable)."""
    path = Path(path)
    parent = path.parent
    if path.is_dir():
        raise DepthnavError(f"{option} {path} is a directory; give a file path")
    if not parent.is_dir():
        raise DepthnavError(f"{option} {path}: directory {parent} does not exist; create it first")
    if not os.access(parent, os.W_OK):
        raise DepthnavError(f"{option} {path}: directory {parent} is not writable; choose another path")
