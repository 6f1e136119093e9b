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


def in_turns(cases: dict[str, tuple[Callable[[], Any], int]], warmup: int = 1) -> dict[str, tuple[list[float], Any]]:
    """`name -> (fn, repeats)`: `warmup` untimed rounds of every case, then rounds in which each case with
    repeats left is timed once, in turn: on a shared machine a load that comes and goes then falls on every
    case alike. Returns `name -> (times, the last result)`."""
    for name, (_, repeats) in cases.items():
        if repeats < 1:
            raise ValueError(f"repeats of {name!r} = {repeats} is outside the valid range [1, inf)")
    out = {name: ([], None) for name in cases}
    for _ in range(warmup):
        for name, (fn, _) in cases.items():
            out[name] = (out[name][0], fn())
    for k in range(max(n for _, n in cases.values())):
        for name, (fn, n) in cases.items():
            if k < n:
                t0 = time.perf_counter()
                result = fn()
                out[name][0].append(time.perf_counter() - t0)
                out[name] = (out[name][0], result)
    return out


def interleaved_medians(cases: dict[str, Callable[[], Any]], repeats: int, warmup: int = 1) -> dict[str, float]:
    """Median seconds of each case, the cases taking turns within every repeat (after `warmup` untimed
    rounds): `in_turns` with one repeat count for all."""
    if repeats < 1:
        raise ValueError(f"repeats = {repeats} is outside the valid range [1, inf)")
    timed = in_turns({name: (fn, repeats) for name, fn in cases.items()}, warmup)
    return {name: statistics.median(times) for name, (times, _) in timed.items()}
