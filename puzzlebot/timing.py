"""Timing helpers for benchmarks: medians of repeated warm runs, alone or interleaved."""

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


def interleaved_medians(cases: dict[str, Callable[[], Any]], repeats: int, warmup: int = 1) -> dict[str, float]:
    """Median seconds of each case, the cases taking turns within every repeat (after `warmup` untimed
    rounds): on a shared machine a load that comes and goes then falls on every case alike."""
    if repeats < 1:
        raise ValueError(f"repeats = {repeats} is outside the valid range [1, inf)")
    for _ in range(warmup):
        for fn in cases.values():
            fn()
    times = {name: [] for name in cases}
    for _ in range(repeats):
        for name, fn in cases.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(t) for name, t in times.items()}
