"""Is a depth frame unlike the images a model was trained on? The out-of-distribution check.

A model normalises every pixel by the training images' per-pixel mean and std
(:mod:`depthnav.learn.preprocess`): z = (d - mean) / std, with no return read as ``fill`` metres.
On the model's own camera most pixels stay within a few units (the floor rows barely vary), while
a camera mounted higher, tilted or seeing a room the simulator never drew pushes whole row bands
to tens or hundreds of units. The check splits the rows into ``bands`` equal bands and counts, per
band, the share of pixels with z > +bound (farther than training ever was) and z < -bound
(nearer). The limits are calibrated on training images: the largest share any of them reached in
that band and direction, plus a margin (wider for few images). A frame whose share exceeds a limit is flagged.

The reference travels in the model file's metadata (``ood``, :func:`reference_to_meta`), so the
check needs no torch and runs for every model format.
"""

from __future__ import annotations

import base64
import math
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

OOD_VERSION = 1
BANDS = 8
"""Row bands of the check, top to bottom."""
BOUND = 6.0
"""|z| beyond which a pixel counts as unlike training, in units of the training std."""
MARGIN = 0.05
"""Added to the largest share seen in training: the limit of each band and direction."""
SIDES = ("farther", "nearer")


def effective_stats(mean: np.ndarray, std: np.ndarray, valid_fraction: np.ndarray, fill: float,
                    min_std: float) -> tuple[np.ndarray, np.ndarray]:
    """The (H, W) float32 mean and std the network normalises with: never-valid pixels use mean
    ``fill`` and std 1, and std is floored at ``min_std`` (metres)."""
    valid = np.asarray(valid_fraction) > 0
    mean_eff = np.where(valid, mean, fill).astype(np.float32)
    std_eff = np.maximum(np.where(valid, std, 1.0), min_std).astype(np.float32)
    return mean_eff, std_eff


@dataclass
class OodReference:
    """What a frame is compared with: the normalisation and the calibrated limits."""

    mean: np.ndarray
    """(H, W) float32 metres."""
    std: np.ndarray
    """(H, W) float32 metres."""
    fill: float
    bound: float
    bands: np.ndarray
    """(K, 2) int first and one-past-last row of each band."""
    limits: np.ndarray
    """(K, 2) largest allowed share of pixels farther / nearer than the bound."""
    calibration: dict[str, Any]
    """Where the limits came from: images, files, the largest shares seen, the margin."""


@dataclass
class OodCheck:
    """One frame's verdict."""

    flagged: bool
    shares: np.ndarray
    """(K, 2) share of pixels beyond the bound per band, farther / nearer."""
    excess: float
    """Largest share - limit over bands and sides (above 0: flagged), a share of the band's pixels."""
    band: int
    side: int
    rows: tuple[int, int]

    def describe(self, ref: OodReference) -> str:
        """One clause saying where the frame differs most, e.g. "rows 105-119: 96% of pixels
        farther than in training (at most 5% there)"."""
        share, limit = self.shares[self.band, self.side], ref.limits[self.band, self.side]
        return (f"rows {self.rows[0]}-{self.rows[1] - 1}: {100 * share:.0f}% of pixels {SIDES[self.side]} than in "
                f"training by over {ref.bound:g} std (at most {100 * limit:.0f}% there)")


def row_bands(height: int, bands: int = BANDS) -> np.ndarray:
    """(K, 2) int row ranges splitting ``height`` rows into ``bands`` near-equal bands."""
    edges = np.linspace(0, height, min(bands, height) + 1).round().astype(np.int64)
    return np.stack([edges[:-1], edges[1:]], axis=1)


def band_shares(depth: np.ndarray, mean: np.ndarray, std: np.ndarray, fill: float, bound: float,
                bands: np.ndarray) -> np.ndarray:
    """(B, K, 2) share of each band's pixels with z > bound and with z < -bound.

    Args:
        depth: (B, H, W) or (H, W) metres, NaN = no return (read as ``fill``, as the model does).
    """
    d = np.asarray(depth, dtype=np.float32)
    d = d[None] if d.ndim == 2 else d
    d = np.where(np.isfinite(d), d, np.float32(fill))
    z = (d - mean[None]) / std[None]
    out = np.empty((d.shape[0], len(bands), 2))
    for k, (r0, r1) in enumerate(bands):
        part = z[:, r0:r1].reshape(d.shape[0], -1)
        out[:, k, 0] = np.mean(part > bound, axis=1)
        out[:, k, 1] = np.mean(part < -bound, axis=1)
    return out


def calibrate(images: Iterable[np.ndarray], mean: np.ndarray, std: np.ndarray, fill: float,
              source: dict[str, Any], bound: float = BOUND, margin: float = MARGIN) -> OodReference:
    """The reference of training ``images`` (an iterable of (B, H, W) metre blocks) under the
    model's effective ``mean`` and ``std``: each limit is the largest share seen plus ``margin``
    plus 1 / sqrt(images) (0.022 at 2,000 images, 0.13 at 60)."""
    bands = row_bands(mean.shape[0])
    worst = np.zeros((len(bands), 2))
    n = 0
    for block in images:
        shares = band_shares(block, mean, std, fill, bound, bands)
        worst = np.maximum(worst, shares.max(axis=0))
        n += shares.shape[0]
    if n == 0:
        raise ValueError("calibrate needs at least one image")
    margin = margin + 1.0 / math.sqrt(n)  # the largest of few images understates the spread
    limits = np.minimum(worst + margin, 1.0)
    calibration = {**source, "images": n, "largest_shares": worst.round(4).tolist(), "margin": round(margin, 4)}
    return OodReference(mean.astype(np.float32), std.astype(np.float32), float(fill), float(bound),
                        bands, limits, calibration)


def check_frame(ref: OodReference, depth: np.ndarray) -> OodCheck:
    """The verdict on one (H, W) depth image (metres, NaN = no return) of the model's size."""
    shares = band_shares(depth, ref.mean, ref.std, ref.fill, ref.bound, ref.bands)[0]
    over = shares - ref.limits
    band, side = np.unravel_index(int(np.argmax(over)), over.shape)
    rows = (int(ref.bands[band, 0]), int(ref.bands[band, 1]))
    return OodCheck(bool(np.any(over > 0)), shares, float(over[band, side]), int(band), int(side), rows)


def _pack(array: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(array, dtype="<f4").tobytes()).decode("ascii")


def _unpack(text: str, shape: tuple[int, int]) -> np.ndarray:
    return np.frombuffer(base64.b64decode(text), dtype="<f4").reshape(shape).astype(np.float32)


def reference_to_meta(ref: OodReference) -> dict[str, Any]:
    """The JSON-ready form stored as a model file's ``ood`` entry (arrays as base64 float32)."""
    return {"version": OOD_VERSION, "image_size": list(ref.mean.shape), "mean": _pack(ref.mean),
            "std": _pack(ref.std), "fill": ref.fill, "bound": ref.bound, "bands": ref.bands.tolist(),
            "limits": ref.limits.tolist(), "calibration": ref.calibration}


def reference_from_meta(meta: dict[str, Any]) -> OodReference:
    """The reference a model file's ``ood`` entry describes; ValueError when it is malformed."""
    if meta.get("version") != OOD_VERSION:
        raise ValueError(f"ood version {meta.get('version')} (this depthnav reads {OOD_VERSION})")
    h, w = (int(v) for v in meta["image_size"])
    bands, limits = np.asarray(meta["bands"], dtype=np.int64), np.asarray(meta["limits"], dtype=np.float64)
    if bands.shape != limits.shape or bands.ndim != 2 or bands.shape[1] != 2:
        raise ValueError("ood bands and limits must both be (K, 2)")
    return OodReference(_unpack(meta["mean"], (h, w)), _unpack(meta["std"], (h, w)), float(meta["fill"]),
                        float(meta["bound"]), bands, limits, dict(meta.get("calibration", {})))
