"""The one rule for output paths, applied before any work so a bad path fails fast with one line."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from depthnav.errors import DepthnavError


def require_writable(path: Path, option: str) -> None:
    """Raise unless ``path`` can be created or replaced (its directory exists and is writable)."""
    path = Path(path)
    if path.is_dir():
        raise DepthnavError(f"{option} {path} is a directory; give a file path")
    _require_parent(path, option)


def _require_parent(path: Path, option: str) -> None:
    parent = path.parent
    if not parent.is_dir():
        raise DepthnavError(f"{option} {path}: directory {parent} does not exist; create it first")
    if not os.access(parent, os.W_OK):
        raise DepthnavError(f"{option} {path}: directory {parent} is not writable; choose another path")


def prepare_output(path: Path, *, overwrite: bool, directory: bool = False, option: str = "--out",
                   resumable: bool = False) -> None:
    """Refuse, overwrite or create an output, the same way for every command.

    - An output of the wrong kind (a directory where a file goes, or the reverse) is refused.
    - An existing output is refused unless ``overwrite`` (the message names ``--resume`` too when
      the command is ``resumable``).
    - Its directory must exist and be writable.
    - A directory output is then created empty (an old one is removed first); a file output is
      left alone: its writer builds the new file aside and renames it over the old one only when
      it is complete, so a failed run keeps the old file.
    """
    path = Path(path)
    if directory and path.exists() and not path.is_dir():
        raise DepthnavError(f"{option} {path} is a file; give a directory path for the run")
    if not directory and path.is_dir():
        raise DepthnavError(f"{option} {path} is a directory; give a file path such as {path / 'out'}")
    if path.exists() and not overwrite:
        resume = "--resume to continue it, " if resumable else ""
        raise DepthnavError(f"{option} {path} already exists; pass {resume}--overwrite to replace it, "
                            "or choose another path")
    _require_parent(path, option)
    if directory:
        if path.exists():
            shutil.rmtree(path)
        try:
            path.mkdir()
        except OSError as exc:
            raise DepthnavError(f"cannot create {option} {path} ({exc.strerror}); choose another path") from None
