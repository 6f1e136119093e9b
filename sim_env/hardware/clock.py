"""Clocks for the bridge and the simulated board: wall time (optionally sped up) or virtual time.

The bridge never calls `time` directly: every wait, timeout and limit reads
an injected clock, so the on-time, duty-cycle and watchdog rules run exactly
and instantly under a `VirtualClock` in tests and on the simulated board.
"""

from __future__ import annotations

import math
import time


class WallClock:
    """Monotonic wall time, `scale` simulated seconds per real second (1 for real hardware)."""

    def __init__(self, scale: float = 1.0):
        if not 0 < scale < math.inf:
            raise ValueError(f"time scale = {scale} is invalid; valid range: (0, inf)")
        self.scale = scale
        self._t0 = time.monotonic()

    def now(self) -> float:
        return (time.monotonic() - self._t0) * self.scale

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds / self.scale)


class VirtualClock:
    """Time that moves only when someone sleeps: a run takes no wall time and is exactly repeatable."""

    def __init__(self, start: float = 0.0):
        self.t = float(start)

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self.t += seconds


def clock_for(scale: float) -> WallClock | VirtualClock:
    """The clock for a time scale: `inf` is virtual time, anything else wall time sped up by `scale`."""
    return VirtualClock() if scale == math.inf else WallClock(scale)
