"""Model files with chosen metadata for the predict tests: the session's TorchScript export with
its ``depthnav.json`` rewritten, e.g. with an out-of-distribution reference calibrated here on
the tiny files' images (so that they pass it by construction) or with none."""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any, Callable

import h5py
import numpy as np

from depthnav.ood import calibrate, effective_stats, reference_to_meta


def rewrite_meta(src: Path, out: Path, change: Callable[[dict[str, Any]], None]) -> Path:
    """A copy of the TorchScript model file ``src`` at ``out`` whose metadata ``change`` edited in place."""
    import torch

    extra = {"depthnav.json": ""}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        module = torch.jit.load(str(src), _extra_files=extra)
        meta = json.loads(extra["depthnav.json"])
        change(meta)
        torch.jit.save(module, str(out), _extra_files={"depthnav.json": json.dumps(meta)})
    return out


def ood_entry(*files: Path, fill: float = 5.0) -> dict[str, Any]:
    """An ``ood`` entry calibrated on every image of ``files``, with their own per-pixel stats."""
    blocks = []
    for path in files:
        with h5py.File(path) as f:
            blocks.append(f["depth"][:].astype(np.float32))
    stack = np.concatenate(blocks)
    valid = np.isfinite(stack).mean(axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # never-valid pixels
        mean, std = np.nanmean(stack, axis=0), np.nanstd(stack, axis=0)
    mean_eff, std_eff = effective_stats(np.nan_to_num(mean), np.nan_to_num(std), valid, fill, 0.01)
    return reference_to_meta(calibrate(blocks, mean_eff, std_eff, fill, {"files": [str(p) for p in files]}))


def with_ood(src: Path, out: Path, *files: Path) -> Path:
    entry = ood_entry(*files)
    return rewrite_meta(src, out, lambda meta: meta.update(ood=entry))


def without_ood(src: Path, out: Path) -> Path:
    return rewrite_meta(src, out, lambda meta: meta.pop("ood", None))
