"""Depth in sensor_msgs/CompressedImage messages: compressed_depth_image_transport's
``compressedDepth`` (the ``.../compressedDepth`` topics ROS cameras publish beside the raw one).

The message's ``format`` reads ``"16UC1; compressedDepth png"`` or ``"32FC1; compressedDepth png"``
(older publishers: ``"16UC1; compressedDepth"``, no codec, which is PNG). Its ``data`` is a
12-byte header (int32 little-endian compression format, then float32 depthQuantA and
depthQuantB) followed by a PNG; some older publishers wrote the PNG alone, with no header (told
apart by the PNG signature at byte 0). The PNG is 16-bit greyscale:

- for ``16UC1``, the raw 16-bit depth: millimetres, 0 = no return;
- for ``32FC1``, quantised inverse depth q: depth = depthQuantA / (q - depthQuantB) metres,
  q = 0 = no return.

The ``rvl`` codec of newer transports is refused with the way out (republish as png), and a
CompressedImage whose format is not compressedDepth (jpeg or png colour) is not depth.
"""

from __future__ import annotations

import io
import struct
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from depthnav.deploy.depth_image import FrameError, check_depths

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
HEADER_BYTES = 12
"""int32 compression format + float32 depthQuantA + float32 depthQuantB."""
TRANSPORT = "compressedDepth"
DEPTH_ENCODINGS = ("16UC1", "32FC1")
REPUBLISH = ("republish it with the png codec (ros2 param set <camera node> <topic>.compressedDepth.format png) or "
             "as raw images (ros2 run image_transport republish compressedDepth raw), and record again")


@dataclass(frozen=True)
class DepthFormat:
    """A compressedDepth message's format: the original image encoding and the codec."""

    encoding: str
    codec: str
    """``png`` or ``rvl`` (an older format string without a codec is png)."""


def depth_format(fmt: str) -> DepthFormat | None:
    """The compressedDepth format ``fmt`` names, or None when it is not compressedDepth (a colour
    CompressedImage: "jpeg", "bgr8; jpeg compressed bgr8", ...)."""
    parts = [p.strip() for p in str(fmt).split(";")]
    transport = [p for p in parts if p.split()[:1] == [TRANSPORT]]
    if not transport:
        return None
    words = transport[0].split()
    encoding = next((p for p in parts if p in DEPTH_ENCODINGS), parts[0] if parts[0] != transport[0] else "")
    return DepthFormat(encoding, words[1].lower() if len(words) > 1 else "png")


def decode_compressed(msg: Any, spec: str) -> np.ndarray:
    """(height, width) float32 metres of a compressedDepth sensor_msgs/CompressedImage, NaN = no
    return; a one-line :class:`~depthnav.deploy.depth_image.FrameError` for another format, the
    rvl codec or damaged data (a PNG that does not decode, a header or depths no camera gives)."""
    fmt = depth_format(msg.format)
    if fmt is None:
        raise FrameError(spec, f"CompressedImage format {str(msg.format)[:60]!r} is not compressedDepth (a colour "
                               "image, not depth); choose the camera's depth topic with --topic")
    if fmt.codec != "png":
        raise FrameError(spec, f"compressedDepth codec {fmt.codec!r} is not supported (depthnav reads png); "
                               + REPUBLISH)
    if fmt.encoding not in DEPTH_ENCODINGS:
        raise FrameError(spec, f"compressedDepth of encoding {fmt.encoding!r} is not a depth encoding depthnav "
                               f"reads ({' or '.join(DEPTH_ENCODINGS)})")
    data = bytes(msg.data)
    if data.startswith(PNG_SIGNATURE):
        quant = None  # an older publisher: no header
    elif data[HEADER_BYTES:HEADER_BYTES + len(PNG_SIGNATURE)] == PNG_SIGNATURE:
        quant = struct.unpack("<iff", data[:HEADER_BYTES])[1:]
        data = data[HEADER_BYTES:]
    else:
        raise FrameError(spec, "a compressedDepth message holds no PNG (neither at byte 0 nor after the "
                               f"{HEADER_BYTES}-byte header); check the recording")
    values = _png16(data, spec)
    if fmt.encoding == "16UC1":
        depth = values.astype(np.float32) / 1000.0
        check_depths(depth, spec)
        depth[values == 0] = np.nan
        return depth
    if quant is None:
        raise FrameError(spec, "a 32FC1 compressedDepth message has no header, so no depth quantisation to undo; "
                               + REPUBLISH)
    a, b = quant
    if not (np.isfinite(a) and np.isfinite(b) and a > 0):
        raise FrameError(spec, f"a 32FC1 compressedDepth message's header gives no usable depth quantisation "
                               f"(depthQuantA {a:g}, depthQuantB {b:g}; the transport writes A > 0); check the "
                               "recording, or record the raw depth topic")
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (np.float64(a) / (values.astype(np.float64) - np.float64(b))).astype(np.float32)
    check_depths(np.where(values == 0, 0.0, depth), spec)
    with np.errstate(invalid="ignore"):
        depth[(values == 0) | ~np.isfinite(depth) | (depth <= 0)] = np.nan
    return depth


def _png16(data: bytes, spec: str) -> np.ndarray:
    """The (H, W) uint16 pixels of a 16-bit greyscale PNG."""
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)  # a damaged header's size
            with Image.open(io.BytesIO(data)) as img:
                mode = img.mode
                pixels = np.asarray(img)
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError, EOFError, Image.DecompressionBombWarning,
            Image.DecompressionBombError):  # PIL's errors for damaged data (a bad CRC is a SyntaxError)
        raise FrameError(spec, "a compressedDepth message's PNG does not decode; check the recording") from None
    if pixels.ndim != 2 or mode not in ("I;16", "I;16B", "I;16L", "I"):
        raise FrameError(spec, f"a compressedDepth PNG is {mode}, not 16-bit greyscale; check the recording")
    return pixels.astype(np.uint16)
