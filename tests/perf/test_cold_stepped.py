"""firmware_stepped_cold's clock sleeps before each tick and changes nothing else: the run it
times is the stepped run, tick for tick (so its per-plugin figures are the same work, cold)."""

from __future__ import annotations

import time

import numpy as np

from felfw.cli.run import build_config
from felfw.perf.firmware_bench import SleepBeforeTickClock
from felfw.runtime import run, run_stepped

SIGNALS = ["theta1", "theta2", "u1", "u2", "p1a", "gamma"]


def test_sleeping_before_each_tick_gives_the_stepped_run_bit_for_bit():
    cfg = build_config("RL-80", "bucket-200", None, True, "lift-fast", None, None)  # the plant and ESL
    seconds, gap = 1.0, 0.001
    stepped = run_stepped(cfg, seconds, record=SIGNALS)
    t0 = time.perf_counter()
    cold = run(cfg, seconds, realtime=False, bus=False, record=SIGNALS,
               clock=SleepBeforeTickClock(1.0 / cfg.scheduler.rate_hz, gap))
    wall = time.perf_counter() - t0
    ticks = stepped.report["ticks"]
    assert cold.report["ticks"] == ticks == 100
    assert wall >= ticks * gap  # it did sleep before every tick
    for name in SIGNALS:
        assert np.array_equal(stepped.trace[name], cold.trace[name], equal_nan=True), name
    assert stepped.faults == cold.faults
