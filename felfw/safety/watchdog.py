"""Sensor watchdogs (issue 8): stale, stuck, out of range, noisy, and redundant disagreement.

Each monitor sees one signal's (t, value, stamp, valid) every tick and says which fault kind,
if any, holds now. A fault is raised in the tick it is detected and cleared only after the
condition has been absent for ``clear_s`` (so a flickering sensor doesn't toggle the machine).
Thresholds are in the signal's SI unit.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class MonitorLimits:
    """What 'healthy' means for one signal (SI units of the signal)."""

    timeout_s: float  # a sample older than this is stale
    stuck_s: float  # bit-identical samples for this long are stuck (real sensors' noise > resolution)
    lo: float  # measuring range; outside it the reading is not a physical value
    hi: float
    noise_max: float  # largest median |second difference| over the window (white noise: 1.65 sigma)
    window: int = 20  # samples for the noise estimate


class SignalMonitor:
    """Watches one signal; ``check`` returns the fault kinds present now."""

    def __init__(self, limits: MonitorLimits) -> None:
        self.lim = limits
        self.last_value: float | None = None
        self.same_since: float | None = None
        self.last_seq = -1
        self._hist: deque[float] = deque(maxlen=limits.window + 2)

    def reset(self) -> None:
        self.last_value = None
        self.same_since = None
        self.last_seq = -1
        self._hist.clear()

    def check(self, t: float, value: float, stamp: float, valid: bool, seq: int) -> list[str]:
        lim = self.lim
        kinds: list[str] = []
        fresh = seq != self.last_seq
        self.last_seq = seq
        if not valid or not math.isfinite(stamp) or t - stamp > lim.timeout_s + 1e-9:
            kinds.append("stale")
            return kinds  # nothing else can be judged on an old or invalid value
        if not math.isfinite(value) or value < lim.lo or value > lim.hi:
            kinds.append("range")
        if fresh:
            if value == self.last_value:
                if self.same_since is None:
                    self.same_since = stamp
            else:
                self.same_since = None
            self.last_value = value
            self._hist.append(value)
        if self.same_since is not None and stamp - self.same_since >= lim.stuck_s:
            kinds.append("stuck")
        if len(self._hist) >= self._hist.maxlen and self.noise_level() > lim.noise_max:
            kinds.append("noisy")
        return kinds

    def noise_level(self) -> float:
        """Median |second difference| over the window. A smooth motion contributes ~a dt^2 and a
        hydraulic transient only a few samples, which the median ignores; white noise of std
        sigma gives 0.674 x sqrt(6) sigma = 1.65 sigma."""
        h = list(self._hist)
        if len(h) < 3:
            return 0.0
        d = sorted(abs(h[i] - 2.0 * h[i - 1] + h[i - 2]) for i in range(2, len(h)))
        m = len(d)
        return d[m // 2] if m % 2 else 0.5 * (d[m // 2 - 1] + d[m // 2])


class Debounce:
    """Raise at once, clear after the condition has been absent for clear_s."""

    def __init__(self, clear_s: float) -> None:
        self.clear_s = clear_s
        self.active = False
        self.absent_since: float | None = None

    def update(self, t: float, present: bool) -> tuple[bool, bool]:
        """Returns (raised now, cleared now)."""
        if present:
            self.absent_since = None
            if not self.active:
                self.active = True
                return True, False
            return False, False
        if self.active:
            if self.absent_since is None:
                self.absent_since = t
            if t - self.absent_since >= self.clear_s - 1e-9:
                self.active = False
                self.absent_since = None
                return False, True
        return False, False


def disagreement(position_from_angle: float, measured_position: float) -> float:
    """|h(theta) - x|: the angle sensor against the cylinder-extension sensor, in metres."""
    return abs(position_from_angle - measured_position)
