"""Clocks injected into the scheduler.

SteppedClock: time is tick x period; the scheduler runs as fast as the CPU allows and the
simulator (or a test) is the only thing that advances time. Deterministic.

WallClock: absolute deadlines start + k x period (no drift), sleep until just before the
deadline, then spin. A tick that starts more than one period late skips the missed ticks
(counted, never bunched). Between the sleep and the spin it runs the caller's `idle(k)` once, if
the deadline has not passed, k the tick it waits for: work that is ready before the tick (the
scheduler's between_ticks).
"""

from __future__ import annotations

import time

# The poll of a thread that takes the loop's work from a deque (the bus's put thread,
# felfw.bus.session; the logger's writer, felfw.logbook.recorder). The loop appends and wakes
# nobody: waking a blocked thread is a futex call that costs the waker ~10 us after a 10 ms sleep
# on this VM (0.55 us if the thread is awake), a third of the core's share of the tick. The work
# waits at most this long; each poller costs ~0.5 % of a core (docs/benchmarks.md, tick5b). A figure
# of the loop's timing, so it lives with the clocks, not in either thread's module.
HANDOVER_POLL_S = 0.002


class SteppedClock:
    def __init__(self, period_s: float) -> None:
        self.period = period_s

    def start(self) -> None:
        pass

    def wait_tick(self, k: int, idle=None) -> tuple[int, float]:
        """Returns (tick to run, lateness in s). No waiting, so `idle` is never run: a stepped
        run does the same work whatever the wall clock does."""
        return k, 0.0


class WallClock:
    def __init__(self, period_s: float, spin_s: float = 0.0003) -> None:
        self.period = period_s
        self.spin = spin_s
        self.t0 = 0.0

    def start(self) -> None:
        self.t0 = time.perf_counter()

    def deadline(self, k: int) -> float:
        return self.t0 + k * self.period

    def wait_tick(self, k: int, idle=None) -> tuple[int, float]:
        deadline = self.deadline(k)
        now = time.perf_counter()
        if now - deadline >= self.period:
            # overrun: jump to the latest tick whose deadline has passed (the scheduler counts it)
            k += int((now - deadline) / self.period)
            deadline = self.deadline(k)
            return k, now - deadline
        remaining = deadline - now
        if remaining > self.spin:
            time.sleep(remaining - self.spin)
        if idle is not None and time.perf_counter() < deadline:
            idle(k)
        while True:
            now = time.perf_counter()
            if now >= deadline:
                return k, now - deadline
