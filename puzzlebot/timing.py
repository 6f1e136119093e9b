"""Timing helpers for benchmarks: medians of repeated warm runs."""

from __future__ import annotations

import statistics
import time
from typing import Any, Callable


def median_seconds(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> tuple[float, list[float], Any]:
    """Run `fn` `warmup` times untimed, then `repeats` times; return the median, all times and the last result."""
    if repeats < 1:
        raise ValueError(f"repeats = {repeats} is outside the valid range [1, inf)")
    result = None
    for _ in range(warmup):
        result = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, result
