"""The watchdog's incremental SignalMonitors gives the verdicts of a monitor that sorts its window
every tick: sample by sample on streams built to sit on the thresholds, and in stepped firmware
runs with sensor faults (the same faults, in the same ticks, and the same safety flags)."""

from __future__ import annotations

import math
import random
from collections import deque

import numpy as np
import pytest

import plugins.safety as safety_plugin
from felfw.safety.watchdog import NO_FAULTS, MonitorLimits, SignalMonitors
from tests.safety.helpers import firmware, run_recorded


class SortedWindowMonitor:
    """The reference: the window's |second differences| sorted every tick (the implementation
    before the incremental one, kept as the oracle)."""

    def __init__(self, limits: MonitorLimits) -> None:
        self.lim = limits
        self.last_value = None
        self.same_since = None
        self.last_seq = -1
        self._hist: deque[float] = deque(maxlen=limits.window + 2)

    def reset(self) -> None:
        self.__init__(self.lim)

    def check(self, t, value, stamp, valid, seq) -> list[str]:
        lim = self.lim
        kinds: list[str] = []
        fresh = seq != self.last_seq
        self.last_seq = seq
        if not valid or not math.isfinite(stamp) or t - stamp > lim.timeout_s + 1e-9:
            return ["stale"]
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
        h = list(self._hist)
        if len(h) < 3:
            return 0.0
        d = sorted(abs(h[i] - 2.0 * h[i - 1] + h[i - 2]) for i in range(2, len(h)))
        m = len(d)
        return d[m // 2] if m % 2 else 0.5 * (d[m // 2 - 1] + d[m // 2])


class Reading:
    """A signal as the monitors read it (felfw.signals.Signal's value, stamp, valid and seq)."""

    def __init__(self, value: float, stamp: float, valid: bool = True, seq: int = 1) -> None:
        self.value, self.stamp, self.valid, self.seq = value, stamp, valid, seq


class OneSignal:
    """SignalMonitors watching one Reading, fed by hand: the monitor the tick runs, with the
    reference's check(t, value, stamp, valid, seq) and noise_level()."""

    def __init__(self, limits: MonitorLimits) -> None:
        self.reading = Reading(0.0, 0.0, True, -1)
        self.monitors = SignalMonitors([self.reading], [limits])

    def reset(self) -> None:
        self.monitors.reset()

    def check(self, t, value, stamp, valid, seq):
        r = self.reading
        r.value, r.stamp, r.valid, r.seq = value, stamp, valid, seq
        return self.monitors.check(t).get(0, NO_FAULTS)

    def noise_level(self) -> float:
        return self.monitors.noise_level(0)


class SortedWindowMonitors:
    """SignalMonitors' interface over one reference monitor per signal (the plugin's oracle)."""

    def __init__(self, signals, limits) -> None:
        self.watched = [(s, SortedWindowMonitor(lim)) for s, lim in zip(signals, limits, strict=True)]

    def reset(self) -> None:
        for _, mon in self.watched:
            mon.reset()

    def check(self, t) -> dict[int, list[str]]:
        kinds = {i: mon.check(t, s.value, s.stamp, s.valid, s.seq) for i, (s, mon) in enumerate(self.watched)}
        return {i: k for i, k in kinds.items() if k}


def stream(rng: random.Random, n: int, noise_max: float, dt: float = 0.01):
    """(t, value, stamp, valid, seq) per tick: white noise whose median |second difference|
    (1.65 sigma) wanders across the limit, steps that make exact ties at it, stuck stretches,
    repeated (not fresh) samples, stale stamps, invalid and out-of-range samples."""
    seq, stamp, value = 0, 0.0, 0.0
    sigma, stuck_left, ties = 0.5 * noise_max, 0, False
    for k in range(n):
        t = k * dt
        if rng.random() < 0.02:
            sigma = noise_max * rng.choice([0.2, 0.5, 0.6, 0.606, 0.62, 0.7, 2.0])
            ties = rng.random() < 0.2
        if rng.random() < 0.05:
            yield t, value, stamp, True, seq  # no new sample this tick
            continue
        seq += 1
        # now and then an old sample: stale, or just within or beyond the timeout (0.05 s)
        stamp = t - rng.choice([0.2, 0.05, 0.0500001, 0.0499999]) if rng.random() < 0.03 else t
        if stuck_left > 0:
            stuck_left -= 1  # the same value again: stuck
        elif rng.random() < 0.01:
            stuck_left = rng.randint(3, 30)
        elif rng.random() < 0.01:
            value = rng.choice([5.0, -5.0])  # out of range
        elif ties:
            value = rng.choice([-0.5, 0.5]) * noise_max  # second differences of 0, 1 and 2 x the limit
        else:
            value = 1.0 + rng.gauss(0.0, sigma)
        yield t, value, stamp, rng.random() > 0.01, seq


@pytest.mark.parametrize("window", [20, 7])
def test_verdicts_and_noise_level_match_the_sorted_window_sample_by_sample(window):
    lim = MonitorLimits(timeout_s=0.05, stuck_s=0.1, lo=-4.0, hi=4.0, noise_max=0.01, window=window)
    rng = random.Random(window)
    fast, ref = OneSignal(lim), SortedWindowMonitor(lim)
    seen: dict[str, int] = {}
    for i, (t, v, stamp, valid, seq) in enumerate(stream(rng, 60000, lim.noise_max)):
        got, want = fast.check(t, v, stamp, valid, seq), ref.check(t, v, stamp, valid, seq)
        assert list(got) == want, f"tick {i}: {list(got)} != {want}"
        assert fast.noise_level() == ref.noise_level(), f"tick {i}"
        for kind in want:
            seen[kind] = seen.get(kind, 0) + 1
        if i == 30000:
            fast.reset()
            ref.reset()
    # the streams did exercise every verdict, noisy often on both sides of the limit
    assert {"stale", "range", "stuck", "noisy"} <= set(seen), seen
    assert seen["noisy"] > 1000


def test_exactly_half_above_the_limit_is_decided_by_the_two_middle_values():
    lim = MonitorLimits(timeout_s=1.0, stuck_s=10.0, lo=-1e9, hi=1e9, noise_max=1.0, window=4)
    for above, below, noisy in ((3.0, 0.5, True), (1.5, 0.4, False), (2.0, 0.0, False)):
        # second differences of a sequence with alternating diff sizes: build values whose
        # |second differences| are exactly [above, below, above, below]
        mon = OneSignal(lim)
        ref = SortedWindowMonitor(lim)
        values = [0.0, 0.0]
        for d in (above, below, above, below):
            values.append(2.0 * values[-1] - values[-2] + d)
        for k, v in enumerate(values):
            got, want = mon.check(k * 0.01, v, k * 0.01, True, k), ref.check(k * 0.01, v, k * 0.01, True, k)
            assert list(got) == want
        assert ("noisy" in want) is noisy, (above, below, ref.noise_level())


def test_a_non_finite_sample_is_a_range_fault_and_counts_as_the_largest_difference():
    lim = MonitorLimits(timeout_s=1.0, stuck_s=10.0, lo=-10.0, hi=10.0, noise_max=0.5, window=3)
    mon = OneSignal(lim)
    kinds = [list(mon.check(k * 0.01, v, k * 0.01, True, k)) for k, v in enumerate([0.0, 0.0, 0.0, math.nan, 0.0, 0.0])]
    assert kinds[3] == ["range"]
    # differences [0, inf, inf]: two of three above the limit -> noisy while the NaN is in the window
    assert "noisy" in kinds[4] and mon.noise_level() == math.inf


def test_several_signals_in_one_check_report_only_the_faulty_ones_by_index():
    lim = MonitorLimits(timeout_s=0.05, stuck_s=0.5, lo=-1.0, hi=1.0, noise_max=0.1, window=4)
    sigs = [Reading(0.0, 1.0), Reading(0.5, 1.0), Reading(0.2, 1.0)]
    mons = SignalMonitors(sigs, [lim] * 3)
    healthy = mons.check(1.0)
    assert not healthy and healthy is mons.check(1.0)  # the shared empty answer: nothing allocated
    sigs[0].stamp, sigs[2].value = 0.9, 2.0  # an old sample, an out-of-range one
    for s in sigs:
        s.seq += 1
    assert mons.check(1.0) == {0: ["stale"], 2: ["range"]}
    # the range test is a chained comparison: a non-finite value is out of any range, and an
    # infinite or NaN limit is no bound (as isfinite() and the two comparisons had it)
    for lo, hi in ((-math.inf, math.inf), (math.nan, math.nan), (-1.0, math.inf)):
        one = SignalMonitors([Reading(0.0, 1.0)], [MonitorLimits(1.0, 10.0, lo, hi, 1.0, 3)])
        for k, v in enumerate([1e308, -1e308, math.inf, -math.inf, math.nan, 0.5, -2.0]):
            sample = one._watched[0].signal
            sample.value, sample.seq = v, k + 2
            got = "range" in one.check(1.0).get(0, ())
            want = not math.isfinite(v) or v < lo or v > hi
            assert got == want, (lo, hi, v)


# faults from 5 s: noise on an angle and a pressure, a dropout (which clears), a stuck and an
# out-of-range sensor; the noisy ones are where the noise window decides
FAULT_RUNS = ["fault-theta1-noisy", "fault-p1a-noisy", "fault-theta2-dropout", "fault-p2b-out-of-range",
              "fault-theta1-stuck"]
FLAGS = ["safety_esl_ok", "safety_payload_ok", "u1"]


@pytest.mark.parametrize("scenario", FAULT_RUNS)
def test_stepped_firmware_runs_are_bit_identical_with_the_sorted_window(scenario, monkeypatch):
    runs = {}
    for name, cls in (("incremental", SignalMonitors), ("sorted", SortedWindowMonitors)):
        monkeypatch.setattr(safety_plugin, "SignalMonitors", cls)
        # ESL off: the watchdog is what is compared, and ESL's start-up tuning would be most of the time
        runs[name] = run_recorded(firmware(scenario, seed=2, plugins={"esl": {"enabled": False}}), 8.0, FLAGS)
    fast, ref = runs["incremental"], runs["sorted"]
    assert fast.faults == ref.faults  # code, plugin, tick and message (with the value) of every raise
    assert any(f["code"].startswith("sensor.") for f in ref.faults), "the fault was not detected at all"
    for name in FLAGS:
        assert np.array_equal(fast[name], ref[name], equal_nan=True), name
        assert np.array_equal(fast.valid[name], ref.valid[name]), name
