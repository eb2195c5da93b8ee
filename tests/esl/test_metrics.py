"""The figures of a compare cell (felfw.control.esl_metrics) on traces with known answers."""

import math

import numpy as np
import pytest

from felfw.control.esl_metrics import SteadyErrorTracker, cell_metrics, zero_crossings

DT = 0.01
deg = math.radians


def test_steady_window_starts_settle_s_after_the_command_plateau():
    t = np.arange(0, 12, DT)
    joy = np.interp(t, [0, 1, 1.5, 10, 10.5], [0, 0, -0.6, -0.6, 0])
    # a transient of 1 deg that has decayed to 0.2 deg 2 s after the plateau (t = 3.5 s)
    err = np.where(t < 3.5, deg(1.0), deg(0.2))
    m = cell_metrics(t, err, np.zeros_like(t), joy, np.ones_like(t, bool), settle_s=2.0)
    assert m["steady_error_deg"] == pytest.approx(0.2)
    assert m["steady_lowering_deg"] == pytest.approx(0.2) and m["steady_lifting_deg"] is None
    assert m["peak_error_deg"] == pytest.approx(1.0)
    assert m["steady_window"] == "motion"


def test_pulsed_profile_reports_the_standstill_after_motion():
    t = np.arange(0, 12, DT)
    joy = np.where((t > 1) & (t % 1.0 < 0.5) & (t < 8.5), -1.0, 0.0)
    err = np.where(t < 8.5, deg(2.0), deg(0.3))
    m = cell_metrics(t, err, np.zeros_like(t), joy, np.ones_like(t, bool), settle_s=2.0)
    assert m["steady_window"] == "standstill"
    assert m["steady_error_deg"] == pytest.approx(0.3)


def test_oscillation_counts_crossings_beyond_the_hysteresis():
    t = np.arange(0, 10, DT)
    # 1 Hz swing of 0.1 deg: 2 crossings per second; wiggles inside +-0.02 deg: none
    assert zero_crossings(deg(0.1) * np.sin(2 * np.pi * t), deg(0.02)) / 10 == pytest.approx(2.0, abs=0.15)
    wiggle = deg(0.019) * np.random.default_rng(1).uniform(-1, 1, t.size)
    assert zero_crossings(wiggle, deg(0.02)) == 0


def test_valve_activity_is_command_travel_per_second_and_saturation_share():
    t = np.arange(0, 10, DT)
    u2 = 0.5 * np.sin(2 * np.pi * 0.5 * t)  # travel 4 x amplitude per period = 1.0 per second
    joy = np.where(t > 1, 0.8, 0.0)
    m = cell_metrics(t, np.zeros_like(t), u2, joy, np.ones_like(t, bool), settle_s=1.0)
    assert m["valve_activity"] == pytest.approx(1.0, rel=0.02)
    assert m["tilt_saturated_pct"] == 0.0
    # full opening during the second half of the commanded boom motion
    m = cell_metrics(t, np.zeros_like(t), np.where(t > 5.5, 1.0, 0.0), joy, np.ones_like(t, bool), settle_s=1.0)
    assert m["tilt_saturated_pct"] == pytest.approx(50.0, abs=0.5)


def test_override_and_disengaged_time_do_not_count():
    tr = SteadyErrorTracker(settle_s=1.0)
    for k in range(500):
        t = k * DT
        tr.update(t, -0.5, deg(5.0), engaged=t > 3.0)  # large error only while disengaged
    assert math.degrees(tr.worst["lowering"]) == pytest.approx(5.0)  # engaged from 3 s, window from 4 s
    tr = SteadyErrorTracker(settle_s=1.0)
    for k in range(500):
        tr.update(k * DT, -0.5, deg(5.0), engaged=False)
    assert math.isnan(tr.worst["lowering"])
