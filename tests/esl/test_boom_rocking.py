"""RL-60 + pallet-fork with a full fork, fleet machine 3, lift-fast (issue 14's worst steady miss,
docs/esl.md "The boom's rocking"): without the mode's damping (felfw.control.boom_damping,
boom_damping_gain 0) ESL's loop and the boom's oil-spring mode oscillate at ~2.5 Hz near the top;
the damping (the default) stops it, and so, on this machine, does the feed-forward's boom rate
led by the tilt's own answer lag (felfw.control.boom_rate accel_lead_s, off by default: it
starts the rocking on others). Steady error as `felfw esl compare` scores it, true gamma
against the reference, the machine's static sensor error at engagement taken out. Each run ~3 s."""

from __future__ import annotations

import numpy as np
import pytest

from felfw.cli.common import load
from felfw.cli.esl import RECORD, _tool_free, controller_plugins, esl_cell_metrics
from felfw.runtime import run_stepped
from sim.batch import dealer_calibration
from sim.machine import draw
from sim.runs import sim_config
from sim.scenario import load_scenario

LOADER, IMPLEMENT, MACHINE = "RL-60", "pallet-fork", 3


@pytest.fixture(scope="module")
def cal():
    return dealer_calibration(LOADER, IMPLEMENT, MACHINE)


def lift_fast_full(cal, esl):
    cfg = sim_config(LOADER, IMPLEMENT, "lift-fast", payload="full", machine=MACHINE, calibration=cal,
                     controllers=controller_plugins("proposed", params=esl, flow_limit=True))
    r = run_stepped(cfg, load_scenario("lift-fast").duration_s, record=list(RECORD))
    nominal = load(LOADER, IMPLEMENT)
    m = esl_cell_metrics(r.t, r.trace, _tool_free(nominal, None), draw(LOADER, IMPLEMENT, MACHINE, cfg=nominal), cal)
    rate = np.degrees(r.trace["theta1_dot_true"])
    high = (np.degrees(r.trace["theta1_true"]) > 100.0) & (np.degrees(r.trace["theta1_true"]) < 120.0)
    return m, float(rate[high].max() - rate[high].min())


UNDAMPED = {"boom_damping_gain": 0.0, "boom_rate_accel_lead_s": 0.0}  # main's loop before the damping


def test_the_damping_keeps_the_full_fork_from_rocking_the_boom(cal):
    without, swing_without = lift_fast_full(cal, UNDAMPED)
    damped, swing_damped = lift_fast_full(cal, {})
    # measured 2026-12-24: undamped the boom rate swings 0-15 deg/s between 100 and 120 deg (the
    # tilt held at a constant opening instead: smooth) and the steady error is 1.49 deg; damped
    # the swing is ~2.4 deg/s and the error 0.43 deg
    assert swing_without > 8.0 and without["steady_error_deg"] > 1.0
    assert swing_damped < 4.0
    assert damped["steady_error_deg"] <= 0.6


def test_the_slope_lead_keeps_the_full_fork_from_rocking_the_boom(cal):
    led, swing_led = lift_fast_full(cal, {**UNDAMPED, "boom_rate_accel_lead_s": 0.08})
    # measured 2026-12-24, without the damping: the swing ~2.7 deg/s and the error 0.43 deg
    assert swing_led < 4.0
    assert led["steady_error_deg"] <= 0.5
