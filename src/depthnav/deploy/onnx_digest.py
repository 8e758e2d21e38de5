"""A checksum for ONNX model files, which carry none of their own.

Torch's zip files have a CRC-32 per member (checked by :func:`depthnav.paths.zip_damage`); an ONNX
file is a bare protobuf ``ModelProto``, so a flipped byte in a weight would load as a silently
different model. `depthnav export` stores the SHA-256 of the file's top-level fields, in file
order, in ``metadata_props`` under :data:`DIGEST_KEY` (that one entry left out of the sum), and
:func:`onnx_damage` recomputes it before ONNX Runtime reads the file. The protobuf wire format is
read directly (tags, varints, lengths; the top level and the metadata entries only), so checking
needs neither the ``onnx`` package nor a parse of the graph. Files without the key (exported
before it existed) load unchecked.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Iterator

DIGEST_KEY = "depthnav.sha256"
METADATA_FIELD = 14
"""``ModelProto.metadata_props``: repeated ``StringStringEntryProto`` (key = field 1, value = field 2)."""

_FIXED = {1: 8, 5: 4}
"""Byte sizes of the fixed-width wire types (64- and 32-bit)."""


def _varint(data: bytes, at: int) -> tuple[int, int]:
    """The varint at ``data[at:]`` and the offset after it."""
    value, shift = 0, 0
    while True:
        if at >= len(data) or shift > 63:
            raise ValueError("a varint runs past the end")
        byte = data[at]
        value |= (byte & 0x7F) << shift
        at += 1
        if not byte & 0x80:
            return value, at
        shift += 7


def fields(data: bytes, start: int = 0, end: int | None = None) -> Iterator[tuple[int, int, int, int]]:
    """The fields of the message in ``data[start:end]``: (field number, field start, payload
    start, field end) byte offsets; raises ValueError where the bytes are no protobuf message."""
    end = len(data) if end is None else end
    at = start
    while at < end:
        tag, body = _varint(data, at)
        number, wire = tag >> 3, tag & 7
        if number == 0:
            raise ValueError(f"field number 0 at byte {at}")
        if wire == 0:
            _, stop = _varint(data, body)
        elif wire == 2:
            length, body = _varint(data, body)
            stop = body + length
        elif wire in _FIXED:
            stop = body + _FIXED[wire]
        else:
            raise ValueError(f"wire type {wire} at byte {at}")
        if stop > end:
            raise ValueError(f"field {number} at byte {at} runs past the end")
        yield number, at, body, stop
        at = stop


def _entry_part(data: bytes, body: int, stop: int, number: int) -> bytes | None:
    """Field ``number`` of the metadata entry in ``data[body:stop]`` (1: key, 2: value), or None."""
    for found, _, inner, inner_stop in fields(data, body, stop):
        if found == number:
            return data[inner:inner_stop]
    return None


def digest_and_recorded(data: bytes) -> tuple[str, str | None]:
    """The SHA-256 of ``data`` (a serialized ModelProto) without its :data:`DIGEST_KEY` entry,
    and the digest that entry records (None when it has none)."""
    sha = hashlib.sha256()
    recorded = None
    for number, first, body, stop in fields(data):
        if number == METADATA_FIELD and _entry_part(data, body, stop, 1) == DIGEST_KEY.encode():
            recorded = (_entry_part(data, body, stop, 2) or b"").decode("ascii", "replace")
            continue
        sha.update(data[first:stop])
    return sha.hexdigest(), recorded


def content_digest(data: bytes) -> str:
    """What export records under :data:`DIGEST_KEY` for the serialized model ``data``."""
    return digest_and_recorded(data)[0]


def onnx_damage(path: Path) -> str | None:
    """What is damaged in the ONNX file ``path``, or None when its contents match the digest it
    records (or it records none: an older export, or no protobuf at all, which ONNX Runtime then
    refuses)."""
    data = Path(path).read_bytes()
    try:
        actual, recorded = digest_and_recorded(data)
    except ValueError as exc:
        if DIGEST_KEY.encode() in data:  # one of ours, its structure broken
            return f"its protobuf structure is broken ({exc})"
        return None
    if recorded is None or actual == recorded:
        return None
    return "its contents fail the SHA-256 its metadata records"
