"""Wall-clock timing of a callable, for benchmarks and the latency column of `evaluate`."""

from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np


def median_seconds(fn: Callable[[Any], Any], arg: Any, repeats: int) -> float:
    """Median wall time of ``fn(arg)`` over ``repeats`` calls, after one warm-up call, seconds.
    Runs under ``torch.no_grad`` when torch is the caller's (gradients would distort it)."""
    import torch

    with torch.no_grad():
        fn(arg)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn(arg)
            times.append(time.perf_counter() - t0)
    return float(np.median(times))
