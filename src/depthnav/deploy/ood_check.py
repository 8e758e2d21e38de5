"""The out-of-distribution check as `depthnav predict` applies it: each frame, once in the
model's format (resampled, range cut), is compared with the training statistics the model file
carries (``meta["ood"]``, :mod:`depthnav.ood`), and what was unlike them is said in ``warning:``
lines: one per flagged single image, one summary for a recording."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from depthnav.ood import OodCheck, OodReference, check_frame, reference_from_meta

ADVICE = ("check the camera's mount, tilt and units, or train a model for this camera "
          "(README \"Your own robot\")")


class FrameChecker:
    """The check of one model's frames; without a usable ``ood`` entry it checks nothing and
    :attr:`missing` holds the warning to print once."""

    def __init__(self, meta: dict[str, Any], model: Path | str | None) -> None:
        self.reference: OodReference | None = None
        self.missing: str | None = None
        entry = meta.get("ood")
        if entry is None:
            self.missing = (f"{model} carries no training statistics for the out-of-distribution check (it was "
                            "exported before them); re-export it with this depthnav (`depthnav export`) to have "
                            "each frame checked against its training images")
            return
        try:
            ref = reference_from_meta(entry)
            if list(ref.mean.shape) != list(meta["image_size"]):
                raise ValueError(f"statistics of {ref.mean.shape[1]}x{ref.mean.shape[0]} images")
        except (ValueError, KeyError, TypeError) as exc:
            self.missing = (f"{model}'s training statistics for the out-of-distribution check are unreadable "
                            f"({str(exc)[:80]}); frames are not checked: re-export it with this depthnav")
            return
        self.reference = ref

    def check(self, depth: np.ndarray) -> OodCheck | None:
        """The verdict on one (H, W) model frame (metres, NaN = no return); None without statistics."""
        return None if self.reference is None else check_frame(self.reference, depth)

    def image_warning(self, spec: str, check: OodCheck | None) -> str | None:
        """The warning line (without ``warning: ``) for one image, when it was flagged."""
        if check is None or not check.flagged or self.reference is None:
            return None
        return (f"{spec} is unlike the model's training images ({check.describe(self.reference)}); its prediction "
                f"may mean little: {ADVICE}")

    def recording_warning(self, checks: list[OodCheck | None]) -> str | None:
        """One summary line for a recording's frames, when any was flagged: how many, and the worst."""
        flagged = [i for i, c in enumerate(checks) if c is not None and c.flagged]
        if not flagged or self.reference is None:
            return None
        worst = max(flagged, key=lambda i: checks[i].excess)  # type: ignore[union-attr]
        check = checks[worst]
        assert check is not None
        return (f"{len(flagged)} of {len(checks)} frames are unlike the model's training images (worst: frame "
                f"{worst}, {check.describe(self.reference)}); their predictions may mean little (the CSV's ood "
                f"column marks them): {ADVICE}")
