"""Clocks for the rig loop and the virtual devices: a real monotonic clock and a virtual one.

A clock has ``now() -> s`` and ``sleep_until(t_s)``. The virtual clock jumps instead of sleeping,
so a virtual-rig run is as fast as the computation allows (an "accelerated clock"); every device
model and the loop share one clock, so latencies, time-outs and watchdogs stay consistent.
"""

from __future__ import annotations

import time

__all__ = ["RealClock", "VirtualClock"]


class RealClock:
    """Wall-clock time from ``time.perf_counter`` (s); ``sleep_until`` really sleeps."""

    virtual = False

    def now(self) -> float:
        return time.perf_counter()

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            self.sleep_until(self.now() + duration_s)

    def sleep_until(self, t_s: float) -> None:
        # Sleep most of the way, then spin briefly: time.sleep alone overshoots by ~0.1-1 ms.
        while True:
            remaining = t_s - time.perf_counter()
            if remaining <= 0:
                return
            if remaining > 0.002:
                time.sleep(remaining - 0.001)


class VirtualClock:
    """Simulated time (s) that advances only when someone sleeps; starts at ``start_s``."""

    virtual = True

    def __init__(self, start_s: float = 0.0):
        self._now = float(start_s)

    def now(self) -> float:
        return self._now

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            self._now += duration_s

    def sleep_until(self, t_s: float) -> None:
        if t_s > self._now:
            self._now = float(t_s)
