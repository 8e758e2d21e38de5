"""A recorded depth message checked before it is believed: a sensor_msgs/Image's layout and
values, as :mod:`depthnav.deploy.bag` reads each message of a recording.

A bag whose bytes were damaged (a bad disk, a cut copy, a buggy driver) still deserializes into
messages, with wrong numbers in them. A message is a depth frame only when

- its encoding is a depth encoding: ``16UC1`` or ``mono16`` (uint16 millimetres, 0 = no return)
  or ``32FC1`` (float32 metres, NaN or 0 = no return); others are named;
- its layout adds up: width and height positive, ``step`` (bytes per row) at least width times
  the pixel's bytes, and the data exactly ``height * step`` bytes, as sensor_msgs/Image defines;
- ``is_bigendian`` is 0 or 1 (either byte order is read);
- its depths are a camera's (:func:`check_depths`): at most :data:`IMPLAUSIBLE_SHARE` of the
  returns negative, beyond :data:`MAX_PLAUSIBLE_DEPTH` or under :data:`MIN_PLAUSIBLE_DEPTH`
  (what a float's garbage bytes give: random exponents, denormals), and, in millimetres, at most
  half of them beyond :data:`FAR_DEPTH` (what a uint16 frame read in the wrong byte order gives).

Otherwise :class:`FrameError` says what is wrong; a recording skips that message with a
``warning:`` and ranks the others.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from depthnav.errors import DepthnavError

ENCODINGS = {"16UC1": 2, "mono16": 2, "32FC1": 4}
"""Depth encodings read -> bytes per pixel."""
MIN_PLAUSIBLE_DEPTH, MAX_PLAUSIBLE_DEPTH = 1e-3, 1e3
"""Metres: a return nearer than a millimetre or farther than a kilometre is no depth camera's."""
FAR_DEPTH = 20.0
"""Metres: depth cameras see to about 10 m; a frame with most returns beyond is not one."""
IMPLAUSIBLE_SHARE = 0.05
"""Largest share of a frame's returns (finite, non-zero values) outside the plausible range
before the frame is called corrupt (a few odd pixels are cut to no return by the range cut)."""


class FrameError(DepthnavError):
    """One message of a recording that is no depth frame; ``problem`` says why (no source name)."""

    def __init__(self, spec: str, problem: str) -> None:
        super().__init__(f"{spec}: {problem}")
        self.problem = problem


def check_depths(metres: np.ndarray, spec: str, what: str = "its") -> None:
    """A :class:`FrameError` unless the (H, W) depths ``metres`` (before no return is masked:
    NaN, inf and 0 are no return) look like a depth camera's (this module's docstring)."""
    with np.errstate(invalid="ignore", over="ignore"):
        values = np.asarray(metres, dtype=np.float64)
        returns = np.isfinite(values) & (values != 0)
        n = int(returns.sum())
        if n == 0:
            return
        seen = values[returns]
        negative = int((seen < 0).sum())
        huge = int((seen > MAX_PLAUSIBLE_DEPTH).sum())
        tiny = int(((seen > 0) & (seen < MIN_PLAUSIBLE_DEPTH)).sum())
        far = int((seen > FAR_DEPTH).sum())
    bad = negative + huge + tiny
    if bad > IMPLAUSIBLE_SHARE * n:
        raise FrameError(spec, f"{100 * bad / n:.0f}% of {what} {n} returns are no depth a camera measures "
                               f"({negative} negative, {huge} over {MAX_PLAUSIBLE_DEPTH:g} m, {tiny} under "
                               f"{1000 * MIN_PLAUSIBLE_DEPTH:g} mm): its bytes are corrupt; check the recording")
    if far > 0.5 * n:
        raise FrameError(spec, f"{100 * far / n:.0f}% of {what} {n} returns lie beyond {FAR_DEPTH:g} m, farther than "
                               "depth cameras see: its bytes are corrupt or in the wrong byte order (is_bigendian); "
                               "check the recording")


def decode_image(msg: Any, spec: str) -> np.ndarray:
    """(height, width) float32 metres of a sensor_msgs/Image, NaN = no return; a
    :class:`FrameError` for a message that is no depth frame (this module's docstring)."""
    encoding = str(msg.encoding)
    if encoding not in ENCODINGS:
        raise FrameError(spec, f"image encoding {encoding[:40]!r} is not a depth encoding depthnav reads "
                               f"({', '.join(ENCODINGS)})")
    size = ENCODINGS[encoding]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    layout = f"{h} rows of {w} {encoding} pixels, {step} bytes apart"
    if h <= 0 or w <= 0:
        raise FrameError(spec, f"an image of {w}x{h} pixels ({data.size} bytes of data) has no pixels: its header "
                               "is corrupt; check the recording")
    if step < w * size:
        raise FrameError(spec, f"an image's step ({step} bytes a row) is under its width's {w} x {size} bytes of "
                               f"{encoding}: its header is corrupt; check the recording")
    if data.size != h * step:
        raise FrameError(spec, f"an image's data ({data.size} bytes) is not the {h * step} bytes of its {layout}: its "
                               "header or data is corrupt; check the recording")
    if int(msg.is_bigendian) not in (0, 1):
        raise FrameError(spec, f"an image's is_bigendian is {int(msg.is_bigendian)}, neither 0 nor 1: its header is "
                               "corrupt; check the recording")
    rows = data.reshape(h, step)[:, : w * size]
    order = ">" if int(msg.is_bigendian) else "<"
    if size == 2:
        mm = rows.copy().view(f"{order}u2")
        depth = mm.astype(np.float32) / 1000.0
        check_depths(depth, spec)
        depth[mm == 0] = np.nan
        return depth
    depth = rows.copy().view(f"{order}f4").astype(np.float32)
    check_depths(depth, spec)
    with np.errstate(invalid="ignore"):
        depth[~np.isfinite(depth) | (depth <= 0)] = np.nan
    return depth
