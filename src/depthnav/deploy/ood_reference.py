"""The out-of-distribution reference an exported model carries (``meta["ood"]``): the limits of
:mod:`depthnav.ood`, calibrated at export on the checkpoint's own training images.

Up to :data:`CALIBRATION_IMAGES` images are read, evenly spaced through each training file (in
proportion to its samples), normalised with the checkpoint's stats as the network does; a model
trained with ``--augment`` is calibrated on the images as augmented (the same noise, its own
stream), since that is what it learned from. When no training file is left on disk, the run's
validation file stands in; when neither is, the model goes without (predict says so).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

import h5py
import numpy as np

from depthnav.config.noise import resolve_noise
from depthnav.dataset import DEPTH
from depthnav.learn.checkpoint import checkpoint_config, checkpoint_embodiment
from depthnav.noise import SensorNoise
from depthnav.ood import calibrate, effective_stats, reference_to_meta

CALIBRATION_IMAGES = 2000
BLOCK = 250


def _files(ckpt: dict[str, Any]) -> list[tuple[Path, str]]:
    """(path, role) of the training files still on disk, else of the validation file."""
    train = [Path(d["path"]) for d in ckpt.get("datasets", [ckpt["dataset"]])]
    found = [(p, "training") for p in train if p.is_file() and h5py.is_hdf5(p)]
    if found:
        return found
    val = Path(ckpt.get("val_dataset", {}).get("path", "") or "/nonexistent")
    return [(val, "validation")] if val.is_file() and h5py.is_hdf5(val) else []


def _blocks(files: list[tuple[Path, str]], size: tuple[int, int], noise: SensorNoise | None) -> Iterator[np.ndarray]:
    """(B, H, W) metre blocks of the calibration images, evenly spread over the files."""
    counts = []
    for path, _ in files:
        with h5py.File(path, "r") as f:
            ok = DEPTH in f and tuple(f[DEPTH].shape[1:]) == size
            counts.append(int(f[DEPTH].shape[0]) if ok else 0)
    total = sum(counts)
    for (path, _), n in zip(files, counts):
        take = min(n, max(1, round(CALIBRATION_IMAGES * n / total))) if n else 0
        index = np.unique(np.linspace(0, n - 1, take).round().astype(np.int64)) if take else np.zeros(0, np.int64)
        with h5py.File(path, "r") as f:
            for start in range(0, len(index), BLOCK):
                chunk = index[start:start + BLOCK]
                block = np.asarray(f[DEPTH][chunk], dtype=np.float32)
                if noise is not None:
                    block = np.stack([noise.image(img, int(i)) for img, i in zip(block, chunk)])
                yield block


def training_reference(ckpt: dict[str, Any]) -> tuple[dict[str, Any] | None, str]:
    """(the ``ood`` metadata entry or None, a line saying what it was calibrated on)."""
    cfg, embodiment = checkpoint_config(ckpt), checkpoint_embodiment(ckpt)
    files = _files(ckpt)
    if not files:
        return None, ("no out-of-distribution reference: none of the checkpoint's training or validation files "
                      "is on disk, so predict cannot tell when a frame is unlike them")
    stats = {k: v.numpy() for k, v in ckpt["stats"].items()}
    mean, std = effective_stats(stats["mean"], stats["std"], stats["valid_fraction"], cfg.preprocess.fill,
                                cfg.preprocess.min_std)
    setting = resolve_noise(cfg.augment, "augment")
    noise = SensorNoise(setting, embodiment.camera, "export/ood", cfg.seed) if setting.active else None
    source = {"files": [str(p) for p, _ in files], "role": files[0][1], "augment": cfg.augment}
    ref = calibrate(_blocks(files, tuple(mean.shape), noise), mean, std, cfg.preprocess.fill, source)
    return reference_to_meta(ref), (f"out-of-distribution reference: {ref.calibration['images']} {files[0][1]} "
                                    f"images of {', '.join(source['files'])}")
