"""The boom mode's damping through the tilt (felfw.control.boom_damping, eq. D1) as a pure class,
and as the supervisor applies it (felfw.control.self_levelling): no law owns it."""

import math

import pytest

from felfw.control.boom_damping import OilSpringDamping
from felfw.control.self_levelling import ModeSchedule, SelfLevelling
from felfw.control.tilt_controllers import PIController, PIGains

from .plant312 import nominal_valve

DT = 0.01


def test_d1_is_the_gain_through_a_first_order_lag():
    d = OilSpringDamping(2.0, 0.03, DT, (0.0, math.radians(130.0)))
    w_s = math.radians(5.0)  # rad/s: a boom rocking at 5 deg/s on its oil spring
    theta1 = math.radians(100.0)
    out = [d.update(theta1, w_s) for _ in range(3)]  # 0.03 s: one time constant
    assert out[-1] == pytest.approx(2.0 * w_s * (1.0 - math.exp(-1.0)), rel=1e-12)
    for _ in range(100):
        d.update(theta1, w_s)
    assert d.rate == pytest.approx(2.0 * w_s, rel=1e-9)


def test_no_damping_at_the_boom_end_stops():
    """Against a stop p1a moves with no oil spring behind it: the demand decays at the lag."""
    d = OilSpringDamping(2.0, 0.03, DT, (0.0, math.radians(128.0)))
    for _ in range(50):
        d.update(math.radians(100.0), 0.1)
    for _ in range(30):  # 0.3 s = 10 lags at the upper stop
        d.update(math.radians(127.5), 0.1)
    assert abs(d.rate) < 0.2 * math.exp(-9.0)


@pytest.mark.parametrize("gain, lag", [(math.nan, 0.03), (2.0, 0.0), (2.0, -0.01)])
def test_bad_settings_are_refused(gain, lag):
    with pytest.raises(ValueError):
        OilSpringDamping(gain, lag, DT)


def test_the_pi_integral_does_not_take_the_damping_over():
    """The laws' anti-windup tracks their own part of the applied rate: a damping demand at a
    standing error of zero leaves PI's integral at zero (with back-calculation on the whole
    applied rate it would wind to it within its 0.05 s tracking time and cancel it)."""
    pi = PIController(DT, PIGains(kp=8.0, ki=12.0, tracking_time_s=0.05))
    esl = SelfLevelling({"pi": pi}, ModeSchedule("pi", "pi", "pi"), nominal_valve(0.25, 0.6), DT)
    gamma = 0.0
    damping = math.radians(2.0)  # rad/s
    for _ in range(100):
        esl.step(gamma, math.radians(90.0), 0.0, 0.0, True, 0.0, damping_rate=damping)
    assert pi.integral == 0.0
    assert esl.rate == pytest.approx(damping, rel=1e-12)


def test_a_p1a_reading_beyond_its_span_does_not_reach_the_tilt():
    """fault-p1a-out-of-range: p1a jumps to 10 % past the transducer's span at 5 s, and the
    watchdog drops it in that tick. The step must not reach the tilt through dp1a/dt (eq. 3.5,
    D1) or the valve-flow boom rate: the levelling error stays what it is without the fault
    (~0.11 deg in this lift; 0.48 with the step fed through D1, 0.21 through the boom rate alone)."""
    import numpy as np

    from felfw.cli.run import build_config, quiet_live_faults
    from felfw.runtime import run
    from sim.scenario import load_scenario

    name = "fault-p1a-out-of-range"
    cfg = build_config("RL-80", "bucket-200", None, True, name, None, None)
    assert cfg.plugins["esl"].params.get("boom_damping_gain", 2.0) != 0  # the default: damping on
    with quiet_live_faults(True):
        r = run(cfg, load_scenario(name).duration_s, realtime=False, bus=False, record=["gamma_true", "gamma_ref"])
    err = np.degrees(np.abs(r.trace["gamma_true"] - r.trace["gamma_ref"]))
    assert np.nanmax(err) < 0.2
