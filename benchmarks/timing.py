"""Timing helpers shared by the benchmark scripts (imported as ``timing``: a script's own folder
is first on ``sys.path``)."""

from __future__ import annotations

import time

import numpy as np


def call_seconds(fn, repeat: int, warmup: bool = False) -> list[float]:
    """Wall seconds of each of ``repeat`` calls of ``fn`` (after one untimed call if
    ``warmup``)."""
    if warmup:
        fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def median_seconds(fn, repeat: int, warmup: bool = False) -> float:
    """Median wall seconds per call (see call_seconds)."""
    return float(np.median(call_seconds(fn, repeat, warmup)))
