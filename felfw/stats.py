"""Execution-time statistics: a fixed ring of the latest samples per plugin, no allocation per tick.

The ring is an int64 array (array.array), so a summary reads it without copying it into Python
objects, and the two percentiles come from one partial sort (np.partition) instead of a full one
per percentile: the summaries of every plugin are published from inside a tick once a second.
"""

from __future__ import annotations

import math
from array import array

import numpy as np

PERCENTILES = (50.0, 99.0)


class TimingStats:
    """Durations in nanoseconds; p50/p99/max over the last ``window`` samples, max and total over the run."""

    __slots__ = ("_buf", "window", "max_ns", "count", "total_ns")

    def __init__(self, window: int = 4096) -> None:
        if window < 1:
            raise ValueError(f"timing window of {window} samples: expected at least 1")
        self.window = window
        self._buf = array("q", bytes(8 * window))
        self.max_ns = 0
        self.count = 0
        self.total_ns = 0  # over the run: with count, the mean (the core's share of a tick)

    def add(self, ns: int) -> None:
        # the ring's slot and fill follow from count alone (~13 adds a tick: each attribute counts)
        count = self.count
        self._buf[count % self.window] = ns
        self.count = count + 1
        self.total_ns += ns
        if ns > self.max_ns:
            self.max_ns = ns

    @property
    def _n(self) -> int:
        """Samples in the ring."""
        return min(self.count, self.window)

    def percentiles_us(self, qs: tuple[float, ...] = PERCENTILES) -> list[float]:
        """numpy's default (linear) percentiles of the window in µs, from one np.partition."""
        a = np.frombuffer(self._buf, dtype=np.int64, count=self._n)
        n = a.size
        spots = []
        for q in qs:
            pos = (q / 100.0) * (n - 1)
            lo = math.floor(pos)
            spots.append((lo, min(lo + 1, n - 1), pos - lo))
        part = np.partition(a, sorted({k for lo, hi, _ in spots for k in (lo, hi)}))
        out = []
        for lo, hi, frac in spots:
            below, above = float(part[lo]) / 1000.0, float(part[hi]) / 1000.0
            # numpy's _lerp: from the nearer end, so a fraction of 1 lands exactly on `above`
            diff = above - below
            out.append(above - diff * (1.0 - frac) if frac >= 0.5 else below + diff * frac)
        return out

    def summary_us(self) -> dict[str, float]:
        if self._n == 0:
            return {"p50": 0.0, "p99": 0.0, "max": 0.0, "count": 0}
        p50, p99 = self.percentiles_us()
        return {
            "p50": round(p50, 2),
            "p99": round(p99, 2),
            "max": round(self.max_ns / 1000.0, 2),
            "count": self.count,
        }
