"""The rules for the paths a command is given, applied before any work so a bad path fails fast
with one line: the one rule for outputs (refuse, overwrite or create), the check of an input file,
and which kind of saved torch file an input is."""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import zipfile
from pathlib import Path
from typing import Literal

from depthnav.errors import DepthnavError, opening


def require_input_file(path: Path, name: str, missing: str, directory: str | None = None) -> Path:
    """``path`` as a Path, noted as the file being read (:func:`depthnav.errors.opening`), or a
    one-line DepthnavError when it is a directory or does not exist.

    Args:
        path: the input the user gave.
        name: what it is, before the path in messages ("checkpoint", "model file"; "" for none).
        missing: the remedy when it does not exist, e.g. "train one with `depthnav train`".
        directory: the remedy when it is a directory (default: ``missing``).
    """
    path = Path(path)
    opening(path)
    label = f"{name} {path}" if name else str(path)
    if path.is_dir():
        raise DepthnavError(f"{label} is a directory; {directory or missing}")
    if not path.is_file():
        raise DepthnavError(f"{label} does not exist; {missing}")
    return path


def saved_torch_kind(path: Path) -> Literal["model", "checkpoint"] | None:
    """What a file saved by torch holds, from the names in its zip (nothing is unpickled):

    - ``"model"``: a file written by `depthnav export` (a zip holding ``depthnav.json``, or ONNX);
    - ``"checkpoint"``: a ``torch.save`` of plain data (a ``data.pkl`` and no TorchScript code or
      extra files), as `depthnav train` writes;
    - None: neither (not a zip, or another program's scripted or exported module).
    """
    path = Path(path)
    if path.suffix == ".onnx":
        return "model"
    try:
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
    except (zipfile.BadZipFile, OSError):
        return None
    if any(n.endswith("depthnav.json") for n in names):
        return "model"
    if any("/code/" in n or "/extra/" in n for n in names):
        return None
    return "checkpoint" if any(n.endswith("/data.pkl") for n in names) else None


def zip_damage(path: Path) -> str | None:
    """What is damaged in the zip ``path`` (a model file or checkpoint saved by torch): the first
    member whose bytes fail the CRC-32 the zip stores for it, or None when every member checks
    (or the file is no zip: its reader says what it is). torch itself reads tensors without this
    check, so a flipped byte in a weight would otherwise load as a silently different model."""
    try:
        if not zipfile.is_zipfile(path):
            return None
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
    except zipfile.BadZipFile as exc:  # a zip whose directory or a member's header is damaged
        return str(exc)
    except (OSError, EOFError, ValueError, NotImplementedError):
        return None
    return None if bad is None else f"{bad} fails its CRC-32 check"


def require_writable(path: Path, option: str) -> None:
    """Raise unless ``path`` can be created or replaced (its directory exists and is writable)."""
    path = Path(path)
    if path.is_dir():
        raise DepthnavError(f"{option} {path} is a directory; give a file path")
    _require_parent(path, option)


def _require_parent(path: Path, option: str) -> None:
    if not path.name or path.name in (".", ".."):
        raise DepthnavError(f"{option} {str(path)!r} names no file; give a path such as data/out")
    parent = path.parent
    if not parent.is_dir():
        raise DepthnavError(f"{option} {path}: directory {parent} does not exist; create it first")
    if not os.access(parent, os.W_OK):
        raise DepthnavError(f"{option} {path}: directory {parent} is not writable; choose another path")


def prepare_output(path: Path, *, overwrite: bool, directory: bool = False, option: str = "--out",
                   resumable: bool = False, inputs: tuple[Path, ...] = ()) -> Path:
    """Refuse, overwrite or create an output, the same way for every command; returns where to
    write.

    - An output of the wrong kind (a directory where a file goes, or the reverse) is refused.
    - An existing output is refused unless ``overwrite`` (the message names ``--resume`` too when
      the command is ``resumable``).
    - Its directory must exist and be writable.
    - Nothing old is removed here. A file output is returned as is: its writer builds the new file
      under another name and renames it over the old one when it is complete. A directory output
      is created when new; when it exists (and ``overwrite``), an empty ``OUT.new`` beside it is
      returned instead, to be moved over ``OUT`` by :func:`replace_directory` once the new result
      is complete, so an interrupted or failed overwrite leaves the old directory as it was.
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
    for given in inputs:
        inside = directory and path.exists() and Path(given).resolve().is_relative_to(path.resolve())
        if inside or (path.exists() and Path(given).exists() and os.path.samefile(given, path)):
            raise DepthnavError(f"{option} {path} holds the input {given}; replacing it would destroy that "
                                "input; choose another output")
    if not directory:
        return path
    work = aside(path) if path.exists() else path
    if work != path and work.exists():
        shutil.rmtree(work)  # an earlier overwrite that never finished
    try:
        work.mkdir()
    except OSError as exc:
        raise DepthnavError(f"cannot create {option} {work} ({exc.strerror}); choose another path") from None
    return work


def require_new_file(path: Path, option: str, suffixes: tuple[str, ...], inputs: tuple[Path, ...] = ()) -> None:
    """An output path that can be written, ends in one of ``suffixes`` and is none of ``inputs``."""
    require_writable(path, option)
    if path.suffix.lower() not in suffixes:
        raise DepthnavError(f"{option} {path} should end in {' or '.join(suffixes)}")
    for given in inputs:
        if Path(given).exists() and path.exists() and os.path.samefile(given, path):
            raise DepthnavError(f"{option} {path} is one of the inputs; writing it would destroy that input")


class OutputLock:
    """An exclusive lock on an output, held for the whole run: ``OUT.lock`` beside it holds the
    PID of the run that writes OUT, locked with ``fcntl.flock``. A second run on the same output
    is refused at once with one line naming that PID. The lock dies with its process, so a killed
    run never leaves a stale lock; the file is removed when the run ends.
    """

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self.path = self.out.with_name(self.out.name + ".lock")
        self.fd: int | None = None

    def __enter__(self) -> "OutputLock":
        _require_parent(self.out, "--out")
        for _ in range(20):  # a run that just ended may unlink the file we opened: open again
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise DepthnavError(f"cannot create the lock {self.path} ({exc.strerror}); choose an "
                                    "output in a writable directory") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 64).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise DepthnavError(f"{self.out} is being written by another depthnav run (PID {holder}); "
                                    "wait for it to finish or stop it, or choose another output") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.write(fd, str(os.getpid()).encode())
                self.fd = fd
                return self
            os.close(fd)
        raise DepthnavError(f"could not lock {self.path}; retry")

    def __exit__(self, *exc: object) -> None:
        if self.fd is not None:
            try:
                os.unlink(self.path)
            except FileNotFoundError:
                pass
            os.close(self.fd)  # closing releases the lock
            self.fd = None


def aside(out: Path) -> Path:
    """Where a replacement for the directory ``out`` is built: ``OUT.new`` beside it."""
    return out.with_name(out.name + ".new")


def replace_directory(work: Path, out: Path) -> None:
    """Put the finished directory ``work`` at ``out``, replacing an old one only now.

    The old directory is renamed away, the new one renamed into place, then the old one removed;
    a crash between the two renames leaves ``OUT.old`` beside the new ``OUT.new``, never a half
    directory at ``out``."""
    if work == out:
        return
    old = out.with_name(out.name + ".old")
    if old.exists():
        shutil.rmtree(old)
    if out.exists():
        os.replace(out, old)
    os.replace(work, out)
    shutil.rmtree(old, ignore_errors=True)


def file_sha256(path: Path) -> str:
    """The hex SHA-256 of a file's bytes, read 1 MiB at a time (model files, world files, states)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
