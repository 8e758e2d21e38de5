"""How often the out-of-distribution check fires, per test file, for one exported model:

    python -m depthnav.deploy.bench_ood MODEL.onnx OWN_TEST.h5 [OTHER_CAMERA_TEST.h5 ...]

prints, for each file, its camera (mount height, pitch, roll), the images checked, the share
flagged with its 95% Wilson interval, and the median and largest excess (the worst band's share beyond
its limit, above 0 = flagged). The first file is meant to be held-out images of the model's own camera (the aim:
none flagged), the others images of other mounts (the aim: at least 95% flagged).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from depthnav.dataset import DEPTH, open_dataset, stored_config
from depthnav.deploy.modelfile import load_model
from depthnav.errors import DepthnavError
from depthnav.ood import OodReference, check_frame, reference_from_meta


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95% Wilson score interval of k successes in n trials."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def file_row(ref: OodReference, path: Path) -> str:
    """One table row: the file's camera and how often its images were flagged."""
    with open_dataset(path) as f:
        cam = stored_config(f).camera
        if tuple(f[DEPTH].shape[1:]) != ref.mean.shape:
            h, w = ref.mean.shape
            raise DepthnavError(f"{path} holds {cam.width}x{cam.height} images but the model takes {w}x{h}; give "
                                "test files generated at the model's image size")
        images = f[DEPTH][:]
    checks = [check_frame(ref, image) for image in images]
    k, n = sum(c.flagged for c in checks), len(checks)
    lo, hi = wilson(k, n)
    excess = np.array([c.excess for c in checks])
    return (f"| {path.name} | {cam.mount_z:.3f} | {math.degrees(cam.pitch):.1f} | {math.degrees(cam.roll):.1f} | {n} | "
            f"{100 * k / n:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] | {np.median(excess):+.3f} | {excess.max():+.3f} |")


def main(argv: list[str]) -> int:
    if argv[:1] in (["-h"], ["--help"]):
        print(__doc__)
        return 0
    if len(argv) < 2:
        print("error: give a model and at least one test file: python -m depthnav.deploy.bench_ood MODEL.onnx "
              "OWN_TEST.h5 [OTHER_CAMERA_TEST.h5 ...] (see --help)", file=sys.stderr)
        return 2
    try:
        model = load_model(Path(argv[0]), threads=1)
        if "ood" not in model.meta:
            raise DepthnavError(f"{argv[0]} carries no ood reference; export it again with this depthnav")
        try:
            ref = reference_from_meta(model.meta["ood"])
        except (ValueError, KeyError, TypeError) as exc:
            raise DepthnavError(f"{argv[0]}'s ood reference is unreadable ({str(exc)[:80]}); export it again with "
                                "this depthnav") from None
        print(f"{argv[0]}: reference of {ref.calibration['images']} {ref.calibration.get('role', '')} images")
        print("| test file | mount z (m) | pitch (deg) | roll (deg) | images | flagged % [95% CI] | median excess | "
              "max excess |\n|---|---|---|---|---|---|---|---|")
        for name in argv[1:]:
            print(file_row(ref, Path(name)))
    except DepthnavError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
