"""ESL on the simulated loader: the issue's acceptance figures that are cheap enough for CI.
The full comparison is `felfw esl compare` (docs/esl.md); these runs take ~1 s each."""

import math

import numpy as np
import pytest

from .simloop import error_deg, run


@pytest.mark.parametrize("scenario,payload", [("lower-medium", "empty"), ("lower-medium", "full"),
                                              ("lower-slow", "full"), ("lift-fast", "full")])
def test_proposed_levels_within_half_a_degree(scenario, payload):
    r, m = run(scenario, "proposed", payload)
    assert m["steady_error_deg"] <= 0.5
    assert m["peak_error_deg"] <= 2.0
    # the plugin's own report for `felfw run --json` is the same figure; its window follows the
    # plugin's estimated boom rate instead of the simulator's true one, so edges differ by a tick
    rep = r.report["esl"]["steady_error_deg"]
    key = "lowering" if scenario.startswith("lower") else "lifting"
    assert rep[key] == pytest.approx(m["steady_error_deg"], abs=0.02)


def test_payload_schedule_picks_the_row_from_the_hold_pressure():
    r_empty, _ = run("lower-medium", "proposed", "empty", duration=2.0)
    r_full, _ = run("lower-medium", "proposed", "full", duration=2.0)
    e, f = r_empty.report["esl"], r_full.report["esl"]
    # bucket-200 on RL-80: full scale 1200 kg; the hold estimate is within the 15 % FS margin
    assert abs(e["hold_payload_kg"] - 0.0) < 0.15 * 1200
    assert abs(f["hold_payload_kg"] - 1200.0) < 0.15 * 1200
    assert e["tuning_row_payload_max_kg"] < f["tuning_row_payload_max_kg"] == 1200.0
    assert e["proposed"]["observer_bandwidth"] > f["proposed"]["observer_bandwidth"]


def test_pi_integral_winds_up_at_standstill_and_anti_windup_cannot_help():
    # thesis 4.1: more integral gain buys a smaller lowering error, but when the boom stops
    # the integral still carries the lowering compensation and the tilt hunts; no command
    # saturates, so back-calculation anti-windup does not change it. The proposed law's
    # observer sees the boom stop and lets go. The laws themselves: without the supervisor's
    # standstill hold (which puts the tilt to neutral once the boom is still, test_chatter.py).
    stop = 8.5  # s: the driver releases the boom joystick in lower-fast

    def after_stop(controller, params=None):
        r, m = run("lower-fast", controller, "empty", params={**(params or {}), "hold_band_deg": None})
        e = error_deg(r, stop, stop + 3.5)
        t = r.t[(r.t >= stop) & (r.t <= stop + 3.5)]
        unsettled = t[np.abs(e) > 0.05]
        settle = (unsettled.max() - stop) if unsettled.size else 0.0
        big = e[np.abs(e) > 0.03]
        return m, settle, int(np.sum(np.diff(np.sign(big)) != 0)), e

    # the thesis's PI had no feed-forward: the integral alone compensates the lowering
    thesis = {"feedforward": False}
    m_pi, settle_pi, flips_pi, e_pi = after_stop("pi", {**thesis, "pi": {"kp": 8.0, "ki": 100.0}})
    _, _, _, e_no_aw = after_stop("pi", {**thesis, "pi": {"kp": 8.0, "ki": 100.0, "tracking_time_s": 10.0}})
    m_prop, settle_prop, flips_prop, _ = after_stop("proposed", thesis)
    assert m_pi["steady_error_deg"] < 0.1  # what the high integral gain was for
    assert settle_pi > 2.5 and flips_pi >= 5  # hunting after the stop (measured 3.5 s, 6 sign changes)
    assert np.abs(e_pi - e_no_aw).max() < 0.01  # anti-windup has nothing to act on
    assert settle_prop < 1.2 and flips_prop <= 3  # measured 0.29 s, 1
    # with the feed-forward the integral carries only what the boom-rate estimate misses: before the
    # oil spring of chamber a was in the valve-flow model (felfw.control.boom_rate) PI had not settled
    # 3.15 s after the stop; with it neither law leaves 0.05 deg (measured 0.0 s both). That is
    # without the boom mode's damping (felfw.control.boom_damping): with it, ki = 100 hunts again
    # within +-0.09 deg (not settled in 3.5 s) while the proposed law and the default PI (ki 12)
    # stay within 0.04 deg (docs/esl.md, "Damping the rocking")
    undamped = {"boom_damping_gain": 0.0}
    _, settle_pi_ff, _, _ = after_stop("pi", {**undamped, "pi": {"kp": 8.0, "ki": 100.0}})
    _, settle_prop_ff, _, _ = after_stop("proposed", undamped)
    assert settle_pi_ff < 0.5 and settle_prop_ff < 0.5
    _, settle_prop_damped, _, _ = after_stop("proposed")
    assert settle_prop_damped < 0.5


def test_flow_limited_cell_is_flagged_not_hidden():
    # full bucket at full lowering command, 2000 rpm: the pump cannot feed lift and tilt
    # (thesis 4.2), the tilt sits at full opening and no tilt law can hold gamma
    _, m = run("lower-fast", "proposed", "full")
    assert m["tilt_saturated_pct"] > 50.0
    assert m["steady_error_deg"] > 2.0


def test_same_scenarios_on_rl60_pallet_fork_by_config_only():
    for payload in ("empty", "full"):
        _, m = run("lower-medium", "proposed", payload, loader="RL-60", implement="pallet-fork")
        assert m["steady_error_deg"] <= 0.5
        assert m["peak_error_deg"] <= 2.0


@pytest.mark.parametrize("scenario", ["lower-slow", "lower-medium"])
@pytest.mark.parametrize("payload", ["empty", "full"])
def test_tuned_bound_holds_in_steady_lowering(scenario, payload):
    # `felfw esl tune --bound-deg 1.0` on RL-80 + bucket-200: the parameters it prints, pinned
    from felfw.config import load_config
    from felfw.control.tuning import tune_config

    res = tune_config(load_config(loader="RL-80", implement="bucket-200"), 1.0)
    assert res.feasible
    bound = math.degrees(res.guaranteed["lowering"].bound + res.noise_band)
    params = {k: v for k, v in res.config_params().items() if k != "controller"}
    r, m = run(scenario, "proposed", payload, params=params)
    assert r.report["esl"]["proposed"]["k"] == pytest.approx(res.parameters.k, rel=1e-3)
    # the guarantee covers D: the steady part of these runs lowers slower than D's boom rate
    window = (r.t > 3.5) & (np.abs(r.trace["joy_boom"]) > 0.05)
    assert np.abs(r.trace["theta1_dot_true"][window]).max() <= res.bounds["lowering"].boom_rate
    assert m["steady_error_deg"] <= bound


def test_a_tool_at_the_end_of_its_stroke_ends_the_steady_window_and_is_listed():
    # RL-60 lifts a full pallet fork to 128 deg: levelling would need the tool below its -38 deg
    # stop, the end-stop guard holds it 1 deg short and gamma drifts (no law can help). The steady
    # figure is the motion before that (measured 0.08 deg); the peak stays in the cell (2.4 deg)
    from felfw.cli.esl import run_comparison

    out = run_comparison("RL-60", "pallet-fork", ["proposed"], ["lift-fast"], ["full"])
    [cell] = out["cells"]
    [listed] = out["tool_at_stop"]
    assert listed["scenario"] == "lift-fast" and 10.0 < listed["tool_at_stop_pct"] < 50.0
    assert cell["steady_error_deg"] <= 0.5
    assert cell["peak_error_deg"] > 1.0
