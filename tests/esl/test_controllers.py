"""The tilt laws and the ESL supervisor in closed loop over the first-order model (eq. 3.12)."""

import math

import numpy as np
import pytest

from felfw.control.self_levelling import ModeSchedule, SelfLevelling
from felfw.control.tilt_controllers import (
    ADRCController, ADRCGains, PController, PGains, PIController, PIGains, ProposedController, ProposedGains,
    SlidingModeController, SMCGains, STSMCGains, SuperTwistingController,
)

from .plant312 import Plant312, boom_profile, nominal_valve, run_loop, single

DT = 0.01
TAU = 0.04  # s, spool time constant
NOISE = math.radians(0.04)  # rad: gamma from two 0.03 deg sensors
LOWER_FAST = -0.15  # rad/s boom rate (8.6 deg/s)
deg = math.degrees


def make(name):
    return {
        "p": lambda: PController(DT, PGains(kp=6.0)),
        "pi": lambda: PIController(DT, PIGains(kp=6.0, ki=9.0)),
        "smc": lambda: SlidingModeController(DT, SMCGains()),
        "stsmc": lambda: SuperTwistingController(DT, STSMCGains(lipschitz=2.0)),
        "adrc": lambda: ADRCController(DT, ADRCGains(), TAU),
        "proposed": lambda: ProposedController(DT, ProposedGains(), TAU),
    }[name]()


def lowering(law, speed=LOWER_FAST, mismatch=0.7, noise=NOISE):
    """Nominal valve gain off by 1/mismatch (the tuning only knows phi/eta within bounds)."""
    esl = single(law, nominal_valve(0.25 / mismatch, 0.60 / mismatch))
    return run_loop(esl, Plant312(), lambda t: boom_profile(t, speed), noise_rad=noise)


def test_p_steady_error_is_boom_rate_over_loop_gain():
    # type-0 loop: e = w / (kp b/b0); here b/b0 = 0.7
    res = lowering(make("p"), noise=0.0)
    expected = abs(LOWER_FAST) / (6.0 * 0.7)
    assert np.abs(res.window(4, 9)).mean() == pytest.approx(expected, rel=0.03)


@pytest.mark.parametrize("name", ["pi", "adrc", "proposed"])
def test_integrating_laws_remove_the_steady_lowering_error(name):
    res = lowering(make(name))
    assert deg(np.abs(res.window(4, 9)).max()) < 0.1
    assert deg(np.abs(res.error).max()) < 2.0


@pytest.mark.parametrize("name", ["smc", "stsmc"])
def test_sliding_mode_laws_hold_the_lowering_error(name):
    res = lowering(make(name))
    assert deg(np.abs(res.window(4, 9)).max()) < 0.6


def test_pi_winds_up_at_standstill_the_proposed_law_does_not():
    # thesis 4.1: after the boom stops, PI's integral still carries the lowering compensation
    # and drives the implement off; the disturbance observer sees the boom stop and lets go
    # the boom is still from 9.3 s; 1 s later:
    tail_pi = np.abs(lowering(make("pi")).window(10.3, 12)).max()
    tail_prop = np.abs(lowering(make("proposed")).window(10.3, 12)).max()
    assert deg(tail_pi) > 0.25
    assert deg(tail_prop) < 0.05


def test_anti_windup_bounds_the_recovery_from_saturation():
    # boom lowering faster than the tilt can follow (0.35 > 0.25 rad/s at full opening) for 3 s
    def run(tracking):
        law = PIController(DT, PIGains(kp=6.0, ki=9.0, tracking_time_s=tracking))
        esl = single(law, nominal_valve())
        return run_loop(esl, Plant312(), lambda t: boom_profile(t, -0.35, t_on=1.0, t_off=4.0), duration=10.0)
    with_aw, without = run(0.05), run(1e6)
    # gamma falls behind while saturated (e < 0); without anti-windup the integral keeps
    # growing and, once the boom stops, tilts the implement far past the reference
    assert deg(without.window(4.5, 10).max()) > 5.0
    assert deg(with_aw.window(4.5, 10).max()) < 0.1
    assert deg(np.abs(with_aw.window(8, 10)).max()) < 0.05


def scheduled(blend_s=0.2):
    laws = {"pi": make("pi"), "proposed": make("proposed")}
    sched = ModeSchedule(lowering="proposed", lifting="pi", stationary="proposed", blend_s=blend_s)
    return SelfLevelling(laws, sched, nominal_valve(0.25 / 0.7, 0.6 / 0.7), DT)


def test_mode_switch_is_bumpless():
    # lifting runs PI; when the boom stops (~9.2 s) the proposed law takes over. Its observer
    # knows the boom stopped, PI's integral does not: the two demands differ by PI's windup.
    def max_step(blend_s):
        esl = scheduled(blend_s)
        res = run_loop(esl, Plant312(), lambda t: boom_profile(t, 0.15), noise_rad=0.0)
        assert esl.active == "proposed"
        assert deg(np.abs(res.window(4, 9)).max()) < 0.1
        switch = (res.t[1:] > 8.9) & (res.t[1:] < 9.8)
        return np.abs(np.diff(res.rate))[switch].max()  # rad/s per tick (u2 itself jumps the dead zone)
    hard, blended = max_step(0.0), max_step(0.2)
    assert hard > 0.05
    assert blended < 0.2 * hard


def test_driver_override_moves_the_reference():
    esl = single(make("proposed"))
    joy = lambda t: 0.6 if 3.0 <= t < 4.0 else 0.0  # noqa: E731  tilt in for 1 s while lowering
    res = run_loop(esl, Plant312(), lambda t: boom_profile(t, -0.05), joy=joy, noise_rad=0.0)
    held = (res.t >= 3.0) & (res.t < 4.0)
    assert np.all(res.u2[held] == 0.6)
    # after release ESL holds the new angle: the error to the moved reference stays small
    assert deg(np.abs(res.window(4.5, 9)).max()) < 0.1
    assert esl.gamma_ref > 0.0  # the reference moved up with the tilt-in


def test_fault_goes_neutral_until_re_engaged():
    esl = single(make("proposed"))
    esl.step(0.0, 1.5, 0.0, 0.0, True, 0.0)
    assert esl.fault() == 0.0
    assert esl.step(0.1, 1.5, 0.0, -0.1, True, 0.0) == 0.0  # still neutral, error or not
    esl.step(0.1, 1.5, 0.0, 0.0, False, 0.0)  # driver switches ESL off ...
    esl.step(0.1, 1.5, 0.0, 0.0, True, 0.0)  # ... and on: engaged at the current angle
    assert esl.engaged and esl.gamma_ref == 0.1
