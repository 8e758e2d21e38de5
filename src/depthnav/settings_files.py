"""The settings files a run reads, as part of what the run is: each file-valued setting's path
and the SHA-256 of its bytes, recorded where a run is identified (a partial dataset's manifest, a
checkpoint, a navigate run's ``run.yaml``), and the one line that refuses a rerun or ``--resume``
after one of those files changed, so a result never mixes work of two versions of a file.

A setting is file-valued when its value names a file (a noise YAML, a world file, a model file);
a preset or built-in name (``kinect``, ``forest``) is no file, and is left out: what it means is
in the code and the config. A record is keyed by the setting's name, ``noise`` or ``world``, with
an optional ``:qualifier`` where one setting names several files (``model:collision_free``); the
messages name it as the ``noise file``, the ``model file``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Collection, Mapping

from depthnav.errors import DepthnavError
from depthnav.paths import file_sha256

FileRecord = dict[str, str]
"""One settings file as recorded: ``{"path": the path as given, "sha256": 64 hex digits}``."""


def file_records(settings: Mapping[str, str | Path | None],
                 not_files: Collection[str] = ()) -> dict[str, FileRecord]:
    """Setting name -> :data:`FileRecord` of each of ``settings`` whose value names an existing
    file, in ``settings``' order; None, the names in ``not_files`` (presets, built-in worlds)
    and paths that are no file are left out (whoever reads the setting refuses a missing one)."""
    out: dict[str, FileRecord] = {}
    for key, value in settings.items():
        if value is None or str(value) in not_files or not Path(value).is_file():
            continue
        out[key] = {"path": str(value), "sha256": file_sha256(Path(value))}
    return out


def changed_file(before: Mapping[str, Any] | None, now: Mapping[str, FileRecord]) -> tuple[str, str] | None:
    """(setting name, path) of the first of ``now`` that ``before`` recorded at the same path with
    other bytes; None when none did. A setting ``before`` lacks (a record from before files were
    hashed) or names at another path (the config says so already) is not compared."""
    if not before:
        return None
    for key, record in now.items():
        was = before.get(key)
        if isinstance(was, Mapping) and was.get("path") == record["path"] and was.get("sha256") != record["sha256"]:
            return key, record["path"]
    return None


def label(key: str) -> str:
    """How messages name setting ``key``'s file: ``noise`` -> "noise file", ``model:x`` -> "model file"."""
    return f"{key.split(':', 1)[0]} file"


def changed_line(key: str, path: str, since: str, fix: str) -> str:
    """The one line that says setting ``key``'s file at ``path`` changed since ``since`` (e.g.
    "the interrupted run in OUT.partial") and how to go on (``fix``)."""
    return f"{label(key)} {path} changed since {since}; {fix}"


def refuse_changed(before: Mapping[str, Any] | None, now: Mapping[str, FileRecord], since: str, fix: str) -> None:
    """Raise a one-line DepthnavError naming the first settings file of ``now`` that changed since
    ``before`` was recorded (:func:`changed_file`); nothing when none did."""
    changed = changed_file(before, now)
    if changed is not None:
        raise DepthnavError(changed_line(*changed, since, fix))
