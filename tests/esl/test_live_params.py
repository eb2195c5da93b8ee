"""Live params (felfw.config.changes LIVE): a change to one ESL or the flow limiter takes while
running is in effect from the tick after it, with the laws' integrators and the limiter's level
kept; before it the run is bit-identical to one without the change.

In-process stepped sim runs; each change goes the way `felfw param set` sends it (check_change,
then Scheduler.request_params) from an after_tick hook, so it is applied at the start of the
next tick. Trace index k is tick k (100 Hz)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from felfw.config import load_config
from felfw.config.changes import check_change
from felfw.runtime import run

RECORD = ["u1", "u2", "gamma", "gamma_ref", "gamma_true", "theta2", "theta1_dot_true"]
AT = 200  # 2.0 s into lift-medium: the boom lifts at 0.65 lever since 1.5 s, ESL engaged since 0.5 s
LIFT = slice(300, 600)  # 3-6 s: steady lift, 1 s after the change
KP = 8.0  # the P and PI laws' default proportional gain, 1/s


def config(scenario, payload="empty", flow=None, **esl):
    plugins = {"plant": {"params": {"scenario": scenario, "payload": payload}}}
    if esl:
        plugins["esl"] = {"params": esl}
    if flow:
        plugins["flow_limit"] = {"params": flow}
    return load_config("RL-80", "bucket-200", files=["sim"], overrides={"bus": {"enabled": False}, "plugins": plugins})


def stepped(cfg, seconds, plugin="esl", change=None, at=AT, probe=None):
    """A stepped run with `change` to `plugin` after tick `at`; probe(sched, k) is called every tick."""
    def started(sched):
        def hook(k, t):
            if probe is not None:
                probe(sched, k)
            if change is not None and k == at:
                sched.request_params(plugin, check_change(sched, plugin, change))

        sched.after_tick.append(hook)

    return run(cfg, seconds, bus=False, record=RECORD, on_started=started)


def error_deg(r):
    return np.degrees(r.trace["gamma_true"] - r.trace["gamma_ref"])


@pytest.fixture(scope="module")
def p_law():
    cfg = config("lift-medium", controller="p")
    return cfg, stepped(cfg, 6.0)


@pytest.mark.parametrize("gain", [0.0, 0.5])
def test_a_feedforward_gain_change_mid_lift_is_taken_from_the_next_tick(p_law, gain):
    cfg, base = p_law
    r = stepped(cfg, 6.0, change={"feedforward_gain": gain})
    for name in RECORD:  # up to the change: the same run, to the bit
        np.testing.assert_array_equal(r.trace[name][:AT + 1], base.trace[name][:AT + 1], err_msg=name)
    assert r.trace["u2"][AT + 1] != base.trace["u2"][AT + 1]  # the feed-forward enters the P demand at once
    # the P law alone leaves e = (1 - gain) x theta1_dot / kp of the boom rate the feed-forward
    # no longer carries (tilt rate demand = kp e + gain r_ff): measured +0.244 deg for gain 0
    # (predicted 0.246), +0.122 for 0.5
    rate = float(np.mean(base.trace["theta1_dot_true"][LIFT]))
    assert rate > math.radians(1.5)  # the boom really lifts (~2 deg/s)
    grown = float(np.mean(error_deg(r)[LIFT]) - np.mean(error_deg(base)[LIFT]))
    implied = math.degrees((1.0 - gain) * rate / KP)
    assert grown == pytest.approx(implied, rel=0.15), (grown, implied)


def _pi_probe(store):
    def probe(sched, k):
        store[k] = sched.slots["esl"].plugin.esl.laws["pi"].integral

    return probe


@pytest.fixture(scope="module")
def pi_law():
    cfg = config("lift-medium", controller="pi")
    integral: dict[int, float] = {}
    return cfg, stepped(cfg, 4.0, probe=_pi_probe(integral)), integral


def test_a_pi_integral_gain_change_keeps_the_integrator(pi_law):
    cfg, base, base_integral = pi_law
    integral: dict[int, float] = {}
    r = stepped(cfg, 4.0, change={"pi.ki": 24.0}, probe=_pi_probe(integral))
    # the integral carries a large part of the tilt-out demand at the change (rad/s): a reset
    # would take it away in one tick
    rate = float(base.trace["theta1_dot_true"][AT])
    assert abs(base_integral[AT]) > 0.3 * abs(rate)
    # ki only sets how fast the integral moves: the tick after the change still sends the same
    # u2 (the same integral), and the integral moves on by no more than one tick's integration
    np.testing.assert_array_equal(r.trace["u2"][:AT + 2], base.trace["u2"][:AT + 2])
    assert r.trace["u2"][AT + 2] != base.trace["u2"][AT + 2]
    per_tick = max(abs(base_integral[k + 1] - base_integral[k]) for k in range(150, AT))
    assert abs(integral[AT + 1] - integral[AT]) <= 3.0 * per_tick
    assert r.report["esl"]["controller"] == "pi" and integral[AT + 100] != base_integral[AT + 100]


def test_a_pi_proportional_gain_change_steps_u2_by_what_the_gain_implies_and_no_more(pi_law):
    cfg, base, base_integral = pi_law
    integral: dict[int, float] = {}
    holder = {}
    r = stepped(cfg, 4.0, change={"pi.kp": KP / 2}, probe=lambda s, k: (_pi_probe(integral)(s, k),
                                                                        holder.setdefault("esl", s.slots["esl"].plugin)))
    k = AT + 1
    assert integral[AT] == base_integral[AT] and integral[k] == base_integral[k]  # the integrator continues
    valve = holder["esl"].esl.valve
    theta2 = r.trace["theta2"][k]
    gains = valve.rate_gains(theta2)
    delivered = valve.rate_at(r.trace["u2"][k], *gains) - valve.rate_at(base.trace["u2"][k], *gains)
    implied = (KP / 2 - KP) * (r.trace["gamma_ref"][k] - r.trace["gamma"][k])  # rad/s, the P term's change
    assert abs(implied) > 1e-4 and delivered == pytest.approx(implied, rel=0.02, abs=1e-6), (delivered, implied)


def test_a_flow_limit_threshold_change_lowers_the_level_in_effect_and_does_not_reset_it():
    # full bucket lowering fast at 2000 rpm: the limiter holds the boom at a level (-0.664) from ~1.5 s;
    # the follow margin off, or its cap (-0.51) holds the boom below that level and the level never settles;
    # the boom mode's damping off (felfw.control.boom_damping): the figures here were set on the
    # undamped tilt, whose larger opening (|u2| 0.58) leaves the lift less (with it the level is -0.81)
    cfg = config("lower-fast", payload="full", flow={"follow_margin": 0.0}, boom_damping_gain=0.0)
    base = stepped(cfg, 8.0)
    at = 400
    r = stepped(cfg, 8.0, plugin="flow_limit", change={"tilt_high": 0.5}, at=at)
    level = base.trace["u1"][at]
    assert -0.7 < level < -0.6 and np.all(base.trace["u1"][at:790] == level)
    for name in ("u1", "u2"):
        np.testing.assert_array_equal(r.trace[name][:at + 1], base.trace[name][:at + 1], err_msg=name)
    u1 = r.trace["u1"][at + 1:790]
    # the level is kept (a reset would pass the driver's -1.0 until a shortage showed again)
    # and settles lower, where the tilt keeps the new headroom: |u2| near 0.5 instead of 0.58
    assert np.all(u1 >= level) and u1[-1] > 0.9 * level
    tilt = float(np.mean(np.abs(r.trace["u2"][600:790])))
    assert float(np.mean(np.abs(base.trace["u2"][600:790]))) > 0.55 and tilt < 0.52


def test_a_proposed_law_gain_change_keeps_the_observers_estimate():
    # lift-medium runs the proposed law (sim config); its ESO estimates, as z2, the part of the
    # boom motion the feed-forward does not carry
    cfg = config("lift-medium")
    z2: dict[int, dict[int, float]] = {0: {}, 1: {}}

    def probe(i):
        return lambda sched, k: z2[i].__setitem__(k, sched.slots["esl"].plugin.esl.laws["proposed"].eso.z2)

    base = stepped(cfg, 4.0, probe=probe(0))
    r = stepped(cfg, 4.0, change={"proposed.k": 6.0, "proposed.observer_bandwidth": 30.0}, probe=probe(1))
    assert r.report["esl"]["proposed"]["k"] == 6.0 and r.report["esl"]["proposed"]["observer_bandwidth"] == 30.0
    assert base.report["esl"]["proposed"]["k"] != 6.0
    a, b = z2[0], z2[1]
    assert abs(a[AT]) > 0.3 * abs(float(base.trace["theta1_dot_true"][AT])) and a[AT] == b[AT]
    # the new observer starts from the old one's estimate: no jump beyond a few ticks' motion
    per_tick = max(abs(a[k + 1] - a[k]) for k in range(150, AT))
    assert abs(b[AT + 1] - b[AT]) <= 3.0 * per_tick and r.trace["u2"][AT + 1] != base.trace["u2"][AT + 1]


def test_a_schedule_threshold_change_switches_the_law_bumplessly_without_a_reset():
    # scheduled: PI while lifting, the proposed law standing still. Mid-lift (the boom at ~2 deg/s)
    # the still-band is raised above the boom rate: the mode falls to stationary at once and the
    # laws blend over blend_s, as on a real stop; nothing is reset
    cfg = config("lift-medium", controller="scheduled")
    active: dict[int, dict[int, str]] = {0: {}, 1: {}}

    def probe(i):
        return lambda sched, k: active[i].__setitem__(k, sched.slots["esl"].plugin.esl.active)

    base = stepped(cfg, 4.0, probe=probe(0))
    r = stepped(cfg, 4.0, change={"schedule.on_rate_deg_s": 4.0, "schedule.off_rate_deg_s": 3.0}, probe=probe(1))
    assert math.degrees(float(base.trace["theta1_dot_true"][AT])) < 3.0
    assert active[0][AT] == active[1][AT] == "pi" and active[0][AT + 1] == "pi" and active[1][AT + 1] == "proposed"
    assert r.report["esl"]["mode_switches"] == base.report["esl"]["mode_switches"] + 1
    np.testing.assert_array_equal(r.trace["u2"][:AT + 1], base.trace["u2"][:AT + 1])
    steps = np.abs(np.diff(base.trace["u2"][150:AT + 1]))
    assert np.abs(np.diff(r.trace["u2"][AT:AT + 30])).max() <= 2.0 * steps.max()


def test_an_input_timeout_is_live_through_its_port_the_hold_band_too_and_a_start_only_param_is_named():
    cfg = config("lift-medium")
    seen = {}

    def started(sched):
        def hook(k, t):
            if k == 2:
                sched.request_params("esl", check_change(sched, "esl", {"input_timeout_s": 0.08,
                                                                        "hold_band_deg": [0.1, 0.3]}))
                sched.request_params("flow_limit", check_change(sched, "flow_limit", {"joystick_timeout_s": 0.3}))
                try:
                    check_change(sched, "flow_limit", {"joystick_timeout_s": 0.2, "mitigation": False})
                except Exception as exc:  # noqa: BLE001  (the refusal's type and line are asserted)
                    seen["refused"] = (type(exc).__name__, str(exc))
            if k == 3:
                seen["esl"] = sched.slots["esl"].plugin.gamma.timeout
                seen["hold"] = sched.slots["esl"].plugin.esl.hold_band
                seen["flow_limit"] = sched.slots["flow_limit"].plugin.joy_boom.timeout

        sched.after_tick.append(hook)

    run(cfg, 0.1, bus=False, on_started=started)
    assert seen["esl"] == 0.08 and seen["flow_limit"] == 0.3  # the ports were retimed from the next tick
    assert seen["hold"] == pytest.approx((math.radians(0.1), math.radians(0.3)))  # rad in the supervisor
    assert seen["refused"] == ("ConfigError", "flow_limit.mitigation is taken at start; change it in the config "
                                              "and restart")
