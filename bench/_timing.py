"""Shared timing helper for the benchmarks (median wall-clock milliseconds after warm-up)."""

from __future__ import annotations

import statistics
import time


def timed(fn, repeats: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts)
