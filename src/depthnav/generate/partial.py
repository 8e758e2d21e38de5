"""The working directory of an unfinished dataset: ``OUT.partial/``.

Generation writes each block of samples to its own part file there (atomically: written under a
temporary name, then renamed), each stamped with the manifest's hash, its block index and a
checksum, and only the final assembly puts a file at ``OUT``, again by rename. A run killed at
any moment therefore leaves at most a ``.partial`` directory, never a file at ``OUT`` that looks
complete, and a rerun skips the blocks already on disk. A sharded run on dask also keeps its
finished shard files there (``OUT.partial/OUT.shards/``) with a summary of each shard's
statistics (``shard_NNNNN.npz``), and drops a shard's block parts once the shard holds them.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from depthnav.errors import DepthnavError

MANIFEST = "manifest.json"
IDENTITY, BLOCK, CHECKSUM = "__identity__", "__block__", "__checksum__"
"""Arrays every part carries besides the block's own: what made it, and a check of its data."""


def _checksum(arrays: dict[str, np.ndarray]) -> np.ndarray:
    """(32,) uint8 SHA-256 over the arrays' names, dtypes, shapes and bytes, in name order."""
    digest = hashlib.sha256()
    for key in sorted(k for k in arrays if k not in (IDENTITY, BLOCK, CHECKSUM)):
        value = np.ascontiguousarray(arrays[key])
        digest.update(f"{key}:{value.dtype.str}:{value.shape}".encode())
        digest.update(value.tobytes())
    return np.frombuffer(digest.digest(), dtype=np.uint8)


def partial_dir(out: Path) -> Path:
    """Where the unfinished work for ``out`` lives."""
    return out.with_name(out.name + ".partial")


class PartialRun:
    """A ``.partial`` directory: its manifest (what is being generated) and its block files."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self._identity: np.ndarray | None = None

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

    @property
    def identity(self) -> np.ndarray:
        """(32,) uint8 SHA-256 of the manifest: what every part of this run must have been made by."""
        if self._identity is None:
            text = json.dumps(self.manifest(), sort_keys=True).encode()
            self._identity = np.frombuffer(hashlib.sha256(text).digest(), dtype=np.uint8)
        return self._identity

    def done_blocks(self, n_blocks: int) -> set[int]:
        """Blocks whose part file is complete, undamaged and made by this run's manifest; any
        other part (damaged, truncated, or left by another config or seed) is deleted, so it is
        regenerated rather than mixed in. The directory is listed once: the time taken grows
        with the parts on disk, not with ``n_blocks``."""
        return {b for b in sorted(self.block_files(n_blocks)) if self._valid(self.block_path(b), b)}

    def block_files(self, n_blocks: int) -> set[int]:
        """The blocks below ``n_blocks`` that have a part file, unchecked (one directory listing;
        what an interrupted run reports as kept, without reading a part)."""
        return self._numbered("block_", n_blocks, self.block_path)

    def summary_files(self, n_shards: int) -> set[int]:
        """The shards below ``n_shards`` that have a statistics summary, unchecked (one listing)."""
        return self._numbered("shard_", n_shards, self.summary_path)

    def _numbered(self, prefix: str, below: int, path_of: Callable[[int], Path]) -> set[int]:
        """The indices below ``below`` of the files ``path_of(index)`` names that exist here."""
        found: set[int] = set()
        try:
            entries = os.scandir(self.root)
        except FileNotFoundError:
            return found
        with entries:
            for entry in entries:
                name, digits = entry.name, entry.name[len(prefix):-len(".npz")]
                if not (name.startswith(prefix) and name.endswith(".npz") and digits.isascii() and digits.isdigit()):
                    continue
                index = int(digits)
                if index < below and name == path_of(index).name and entry.is_file():
                    found.add(index)
        return found

    def _valid(self, path: Path, index: int) -> dict[str, np.ndarray] | None:
        """The arrays of part ``path`` if it is whole and made by this run as part ``index``;
        otherwise None, and the file is deleted."""
        try:
            arrays = self._load(path)
            ok = (np.array_equal(arrays.pop(IDENTITY), self.identity)
                  and int(arrays.pop(BLOCK)) == index
                  and np.array_equal(arrays.pop(CHECKSUM), _checksum(arrays)))
        except Exception:  # zipfile, numpy and OS errors of a damaged part
            ok = False
        if not ok:
            path.unlink(missing_ok=True)
            return None
        return arrays

    def write_block(self, block: int, arrays: dict[str, np.ndarray]) -> None:
        """Store one block's arrays atomically (keys may contain '/') with what made them: the
        manifest's hash, the block index and a checksum of the arrays."""
        self._write(self.block_path(block), block, {k.replace("/", "__"): v for k, v in arrays.items()})

    def summary_path(self, shard: int) -> Path:
        """The statistics summary of shard ``shard`` (see :mod:`depthnav.generate.shards`)."""
        return self.root / f"shard_{shard:05d}.npz"

    def write_summary(self, shard: int, arrays: dict[str, np.ndarray]) -> None:
        """Store the summary of a written shard, atomically and stamped as a block part is."""
        self._write(self.summary_path(shard), shard, arrays)

    def read_summary(self, shard: int) -> dict[str, np.ndarray] | None:
        """The stored summary of shard ``shard``, or None when there is none made by this run."""
        path = self.summary_path(shard)
        return self._valid(path, shard) if path.is_file() else None

    def remove_blocks(self, blocks: range) -> None:
        """Delete the part files of ``blocks`` (once a shard holds them)."""
        for block in blocks:
            self.block_path(block).unlink(missing_ok=True)

    def _write(self, path: Path, index: int, arrays: dict[str, np.ndarray]) -> None:
        tmp = path.with_name(path.name + ".tmp")
        stored = dict(arrays)
        stored[CHECKSUM] = _checksum(stored)
        stored[IDENTITY] = self.identity
        stored[BLOCK] = np.array(index, dtype=np.int64)
        with open(tmp, "wb") as fh:
            np.savez(fh, **stored)
        os.replace(tmp, path)

    @staticmethod
    def _load(path: Path) -> dict[str, np.ndarray]:
        with np.load(path, allow_pickle=False) as part:
            return {k: part[k] for k in part.files}

    def read_block(self, block: int) -> dict[str, np.ndarray]:
        arrays = self._load(self.block_path(block))
        return {k.replace("__", "/"): v for k, v in arrays.items() if k not in (IDENTITY, BLOCK, CHECKSUM)}

    def remove(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)


class BlocksLeft:
    """The blocks of ``range(n_blocks)`` not in ``done``, in order, made as they are iterated: a
    run of millions of blocks starts at once and holds no list of them."""

    def __init__(self, n_blocks: int, done: set[int]) -> None:
        self.n_blocks, self.done = n_blocks, done
        self.count = n_blocks - sum(1 for b in done if 0 <= b < n_blocks)

    def __len__(self) -> int:
        return self.count

    def __iter__(self) -> Iterator[int]:
        return (b for b in range(self.n_blocks) if b not in self.done)

    def __contains__(self, block: object) -> bool:
        return isinstance(block, int) and 0 <= block < self.n_blocks and block not in self.done


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
