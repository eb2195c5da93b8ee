"""firmware_floor's runs are the stepped firmware with every plugin a no-op: the same core, slots
and ports, and no plugin's work (no output is ever written), so its tick is the core's own."""

from __future__ import annotations

import math

import numpy as np

from felfw.cli.run import build_config
from felfw.perf.firmware_bench import no_op_plugins
from felfw.runtime import run

OUTPUTS = ["gamma", "u1", "u2"]  # gamma's, the flow limiter's and ESL's


def test_no_op_plugins_leave_the_core_running_and_every_output_unwritten():
    cfg = build_config("RL-80", "bucket-200", None, True, "lift-fast", None, None)  # the plant and ESL
    real = run(cfg, 1.5, realtime=False, bus=False, record=OUTPUTS)
    null = run(cfg, 1.5, realtime=False, bus=False, record=OUTPUTS, on_started=no_op_plugins)
    assert real.report["ticks"] == null.report["ticks"] == 150
    assert set(null.report["plugins"]) == set(real.report["plugins"])  # every slot still ran, each tick
    calls = {n: p["calls"] for n, p in null.report["plugins"].items()}
    assert calls == {n: p["calls"] for n, p in real.report["plugins"].items()} and calls["esl"] == 150, calls
    assert np.isfinite(real.trace["gamma"]).all() and np.abs(real.trace["u1"]).max() > 0.1  # the real ones act (the lever rises at 1.06 s)
    for name in OUTPUTS:  # the no-op ones never do
        assert not np.any(np.isfinite(null.trace[name]) & (null.trace[name] != 0.0)), name
    assert not any(math.isnan(v) for v in null.report["tick_us"].values() if isinstance(v, float))
