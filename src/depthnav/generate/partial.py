"""The working directory of an unfinished dataset: ``OUT.partial/``.

Generation writes each block of samples to its own part file there (atomically: written under a
temporary name, then renamed), and only the final assembly puts a file at ``OUT``, again by
rename. A run killed at any moment therefore leaves at most a ``.partial`` directory, never a file
at ``OUT`` that looks complete, and a rerun skips the blocks already on disk.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from depthnav.errors import DepthnavError

MANIFEST = "manifest.json"


def partial_dir(out: Path) -> Path:
    """Where the unfinished work for ``out`` lives."""
    return out.with_name(out.name + ".partial")


class PartialRun:
    """A ``.partial`` directory: its manifest (what is being generated) and its block files."""

    def __init__(self, root: Path) -> None:
        self.root = root

    @property
    def exists(self) -> bool:
        return (self.root / MANIFEST).is_file()

    def create(self, manifest: dict[str, Any]) -> None:
        """Start a fresh directory with this manifest (the directory must not hold another run)."""
        try:
            self.root.mkdir(parents=False, exist_ok=True)
            _atomic_write_bytes(self.root / MANIFEST, json.dumps(manifest, sort_keys=True).encode())
        except OSError as exc:
            raise DepthnavError(f"cannot write under {self.root.parent} ({exc.strerror}); choose an "
                                "--out in a directory that exists and is writable") from None

    def manifest(self) -> dict[str, Any]:
        """The stored manifest; a DepthnavError if it is unreadable."""
        try:
            return json.loads((self.root / MANIFEST).read_text())
        except (OSError, ValueError):
            raise DepthnavError(f"{self.root} holds a damaged manifest; remove that directory or "
                                "pass --overwrite to start over") from None

    def block_path(self, block: int) -> Path:
        return self.root / f"block_{block:06d}.npz"

    def done_blocks(self, n_blocks: int) -> set[int]:
        """Blocks whose part file is on disk and loads."""
        done = set()
        for block in range(n_blocks):
            path = self.block_path(block)
            if path.is_file():
                try:
                    with np.load(path) as part:
                        part.files  # noqa: B018 - opening the zip directory is the check
                    done.add(block)
                except (OSError, ValueError, EOFError):
                    path.unlink()  # a damaged part is regenerated
        return done

    def write_block(self, block: int, arrays: dict[str, np.ndarray]) -> None:
        """Store one block's arrays atomically (keys may contain '/')."""
        path = self.block_path(block)
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as fh:
            np.savez(fh, **{k.replace("/", "__"): v for k, v in arrays.items()})
        os.replace(tmp, path)

    def read_block(self, block: int) -> dict[str, np.ndarray]:
        with np.load(self.block_path(block)) as part:
            return {k.replace("__", "/"): part[k] for k in part.files}

    def remove(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
