"""Sensor watchdogs (issue 8): stale, stuck, out of range, noisy, and redundant disagreement.

The monitors see each watched signal's (value, stamp, valid, seq) every tick, at time t, and say
which fault kinds, if any, hold now. A fault is raised in the tick it is detected and cleared
only after the condition has been absent for ``clear_s`` (so a flickering sensor doesn't toggle
the machine). Thresholds are in the signal's SI unit.
"""

from __future__ import annotations

import sys
from collections import deque
from dataclasses import dataclass
from math import inf
from types import MappingProxyType

BIGGEST = sys.float_info.max


@dataclass(frozen=True)
class MonitorLimits:
    """What 'healthy' means for one signal (SI units of the signal)."""

    timeout_s: float  # a sample older than this is stale
    stuck_s: float  # bit-identical samples for this long are stuck (real sensors' noise > resolution)
    lo: float  # measuring range; outside it the reading is not a physical value
    hi: float
    noise_max: float  # largest median |second difference| over the window (white noise: 1.65 sigma)
    window: int = 20  # samples for the noise estimate


NO_FAULTS: tuple[str, ...] = ()  # a healthy signal's fault kinds (shared, never mutated)
NONE_FAULTY = MappingProxyType({})  # what SignalMonitors.check returns when every signal is healthy


class _Watched:
    """One watched signal's limits and state (SignalMonitors' hot loop reads them as slots)."""

    __slots__ = ("signal", "index", "stale_after", "lo", "hi", "stuck_s", "noise_max", "window", "tie_at",
                 "same_since", "last_seq", "prev", "prev2", "diffs", "above", "full")

    def __init__(self, signal, index: int, limits: MonitorLimits) -> None:
        if limits.window < 1:
            raise ValueError(f"noise window of {limits.window} samples: expected at least 1")
        self.signal, self.index = signal, index
        self.stale_after = limits.timeout_s + 1e-9
        # the range as one chained comparison: not lo <= value <= hi holds exactly when the value
        # is not finite or outside [limits.lo, limits.hi] (an infinite or NaN limit is no bound)
        self.lo = limits.lo if limits.lo >= -BIGGEST else -BIGGEST
        self.hi = limits.hi if limits.hi <= BIGGEST else BIGGEST
        self.stuck_s, self.noise_max, self.window = limits.stuck_s, limits.noise_max, limits.window
        self.tie_at = (limits.window + 1) // 2  # fewer differences above noise_max than this: not noisy
        self.diffs: deque[float] = deque()  # |second differences| of the fresh samples, oldest first
        self.reset()

    def reset(self) -> None:
        self.same_since: float | None = None
        self.last_seq = -1
        self.prev: float | None = None  # the last two fresh values, newest first (prev: the last value)
        self.prev2: float | None = None
        self.diffs.clear()
        self.above = 0  # how many of diffs exceed noise_max
        self.full = False  # diffs holds a whole window


class SignalMonitors:
    """Watches several signals in one call a tick. signals: objects with value, stamp, valid and
    seq (felfw.signals.Signal); limits: one MonitorLimits each. ``check(t)`` returns {index:
    fault kinds} of the signals with a fault now, in their order (the shared, read-only
    NONE_FAULTY when all are healthy, the usual tick: nothing is allocated then).

    The noise check is incremental: each fresh sample adds one |second difference| to a window
    of the last ``limits.window`` and drops the oldest, and a count of the differences above
    ``noise_max`` decides. The median exceeds the limit exactly when more than half of the
    differences do, and cannot when fewer than half do; only when exactly half exceed it (an
    even window) are the two middle values averaged as the median is. So the verdict is the
    one of sorting the window every tick, for every finite sample (tests/safety/test_watchdog_incremental.py).
    A non-finite sample, which is a range fault anyway, counts as an infinite difference.
    """

    def __init__(self, signals, limits) -> None:
        signals, limits = list(signals), list(limits)
        if len(signals) != len(limits):
            raise ValueError(f"{len(signals)} signals and {len(limits)} limits: expected one limit per signal")
        self._watched = [_Watched(s, i, lim) for i, (s, lim) in enumerate(zip(signals, limits))]

    def reset(self) -> None:
        for w in self._watched:
            w.reset()

    def check(self, t: float):
        """t: now (s, finite). {index: [kinds]} of the signals with a fault now: "stale" alone
        (nothing else can be judged on an old or invalid value), else of "range", "stuck", "noisy"."""
        faulty = NONE_FAULTY
        for w in self._watched:  # one loop, no call per signal: this runs every tick
            s = w.signal
            seq, value, stamp = s.seq, s.value, s.stamp
            fresh = seq != w.last_seq
            w.last_seq = seq
            # stale: invalid, a stamp that is not finite, or older than the timeout
            if not (s.valid and t - stamp <= w.stale_after and stamp < inf):
                kinds = ["stale"]
            else:
                kinds = NO_FAULTS
                if not w.lo <= value <= w.hi:
                    kinds = ["range"]
                if fresh:
                    h1, h2 = w.prev, w.prev2
                    if value == h1:
                        if w.same_since is None:
                            w.same_since = stamp
                    else:
                        w.same_since = None
                    w.prev2, w.prev = h1, value
                    if h2 is not None:
                        d = abs(value - 2.0 * h1 + h2)  # written as the sorted-window form was, so the same float
                        if d != d:
                            d = inf  # NaN: a non-finite sample
                        diffs = w.diffs
                        if w.full:
                            if diffs.popleft() > w.noise_max:
                                w.above -= 1
                            diffs.append(d)
                        else:
                            diffs.append(d)
                            w.full = len(diffs) == w.window
                        if d > w.noise_max:
                            w.above += 1
                if w.same_since is not None and stamp - w.same_since >= w.stuck_s:
                    kinds = [*kinds, "stuck"]
                if w.full and w.above >= w.tie_at:
                    twice = 2 * w.above  # more than half above: the median is; exactly half: the middle two decide
                    if twice > w.window or self.noise_level(w.index) > w.noise_max:
                        kinds = [*kinds, "noisy"]
                if not kinds:
                    continue
            if faulty is NONE_FAULTY:
                faulty = {}
            faulty[w.index] = kinds
        return faulty

    def noise_level(self, index: int) -> float:
        """Median |second difference| over signal `index`'s window. A smooth motion contributes
        ~a dt^2 and a hydraulic transient only a few samples, which the median ignores; white
        noise of std sigma gives 0.674 x sqrt(6) sigma = 1.65 sigma."""
        d = sorted(self._watched[index].diffs)
        m = len(d)
        if m == 0:
            return 0.0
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
