"""The pure flow limiter (felfw.safety.flow_limit) on a flow-sharing model of RL-80: the ratios
of eq. 4.4/4.5, the level it finds against the analytic saturation, the release on an rpm
rise, no limit cycling, and the gates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from felfw.safety.flow_limit import FlowLimitSettings, FlowRatioLimiter

from .kinematic_plant import DEG, FlowSharingLoader


def lowering(t: float, stop_s: float = 8.0) -> float:
    """The driver's lever: full lowering from 0.5 s (ramp 0.5 s) until stop_s."""
    return -min(1.0, max(0.0, (t - 0.5) / 0.5)) if t < stop_s else 0.0


def drive(rpm_of_t, duration_s: float = 9.0, noise_deg: float = 0.0, lever=lowering, **limiter):
    """Close the loop; per tick: t, lever, u1, level, error (rad), rpm."""
    plant = FlowSharingLoader(noise_deg=noise_deg)
    lim = FlowRatioLimiter(plant.model.geometry, plant.dt, plant.dead_zone, margin_low=0.6 * plant.margin, **limiter)
    rows = []
    for k in range(int(round(duration_s / plant.dt))):
        t = k * plant.dt
        rpm = rpm_of_t(t)
        th1, th2 = plant.readings()
        gamma = plant.model.kinematics.gamma(th1, th2)
        u1 = lim.step(t, lever(t), th1, th2, engaged=True, u2=plant.u2, error=gamma - plant.gamma_ref, rpm=rpm,
                      pressures=plant.pressures())
        rows.append((t, lever(t), u1, lim.level, plant.gamma - plant.gamma_ref, rpm))
        plant.step(u1, rpm)
    return plant, lim, np.array(rows)


def test_actual_ratio_equals_required_when_levelling_and_shortage_is_one_when_the_tilt_stands():
    plant = FlowSharingLoader()
    geo, kin = plant.model.geometry, plant.model.kinematics
    lim = FlowRatioLimiter(geo, 0.01, plant.dead_zone)
    rate = -6.0 * DEG  # rad/s boom lowering, the tool angle following exactly (dtheta2 = -dtheta1, 4.1)
    for k in range(300):
        th1 = 120 * DEG + rate * k * 0.01
        lim.step(k * 0.01, -1.0, th1, kin.theta2_for_gamma(0.0, th1), engaged=True)
    th2 = kin.theta2_for_gamma(0.0, th1)
    assert lim.r_ref == pytest.approx(geo.required_flow_ratio(th1, th2), rel=0.01)  # eq. 4.4 at the pose
    assert abs(lim.r_difference) < 0.01  # r_act (4.5) = r_ref while levelling
    # x1 = h1^-1(theta1) is curved in time; the observer (double pole at k1/2) lags its rate by
    # 2/(k1/2) = 0.44 s x its change: a few per cent here
    assert lim.theta1_dot == pytest.approx(rate, rel=0.05)
    for k in range(300, 600):  # the tilt stops: no tilt inflow at all
        lim.step(k * 0.01, -1.0, 120 * DEG + rate * k * 0.01, th2, engaged=True)
    assert lim.r_difference > 0.98


def test_enough_flow_passes_the_lever_untouched():
    _, lim, rows = drive(lambda t: 2000.0)
    assert np.array_equal(rows[:, 2], np.clip(rows[:, 1], -1, 1))
    assert lim.saturation_level is None and lim.finds == 0


def test_noisy_angles_and_enough_flow_raise_no_shortage():
    _, lim, rows = drive(lambda t: 2000.0, noise_deg=0.03)  # the sensors' noise (loaders.json)
    assert np.array_equal(rows[:, 2], rows[:, 1]) and lim.finds == 0


def test_starved_lowering_finds_a_level_below_the_saturation_and_levels():
    plant, lim, rows = drive(lambda t: 800.0, noise_deg=0.03)
    t, u1, level, err = rows[:, 0], rows[:, 2], rows[:, 3], rows[:, 4]
    sat = plant.saturation_command(800.0)  # lift + levelling tilt use exactly the pump flow (4.4)
    found = lim.saturation_level
    bl = plant.dead_zone[0]
    # never above the saturation (the tilt keeps headroom), at most 40 % of the opening below
    assert sat <= found < bl
    assert (found - bl) / (sat - bl) > 0.6
    steady = (t >= 3.0) & (t < 8.0)
    assert np.max(np.abs(err[steady])) < 1.0 * DEG
    # no limit cycle: at constant rpm the level never rises during the motion
    motion = t < 8.0
    assert np.all(np.diff(level[motion]) <= 1e-12)
    # the lift command itself settles: no oscillation in the last 4 s of the motion
    tail = (t >= 4.0) & (t < 8.0)
    assert np.ptp(u1[tail]) < 0.01
    # and without the limiter the tilt falls behind by far more (the check above can fail)
    _, _, free = drive(lambda t: 800.0, mitigation=False)
    assert np.max(np.abs(free[steady, 4])) > 10 * DEG


def test_rpm_rise_releases_within_a_second_and_stays_released():
    plant, lim, rows = drive(lambda t: 800.0 if t < 5.0 else 2000.0)
    t, lever, u1, err = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 4]
    limited = np.abs(u1) < np.abs(lever) - 1e-9
    assert limited[(t > 3.0) & (t < 5.0)].all()  # limited at 800 rpm
    after = (t >= 5.0) & (t < 8.0)
    last = t[after][limited[after]]
    release = (last.max() + plant.dt - 5.0) if last.size else 0.0
    assert release <= 1.0
    assert not limited[(t >= 5.0 + release) & (t < 8.0)].any()  # never limited again
    assert lim.releases == 1 and lim.finds == 1
    assert np.max(np.abs(err[(t >= 6.5) & (t < 8.0)])) < 1.0 * DEG


def test_rpm_fall_scales_the_level_down_in_the_same_tick():
    plant = FlowSharingLoader()
    lim = FlowRatioLimiter(plant.model.geometry, plant.dt, plant.dead_zone, margin_low=0.6 * plant.margin)
    for k in range(500):  # starved at 1200 rpm: a level is found
        t = k * plant.dt
        u1 = lim.step(t, lowering(t), *plant.readings(), engaged=True, u2=plant.u2, error=plant.gamma, rpm=1200.0,
                      pressures=plant.pressures())
        plant.step(u1, 1200.0)
    assert lim.limited and not lim.reducing
    dz = -plant.dead_zone[0]
    before = (lim.level - dz) / (1 - dz)
    lim.step(5.0, -1.0, *plant.readings(), engaged=True, u2=0.0, error=0.0, rpm=900.0, pressures=plant.pressures())
    assert (lim.level - dz) / (1 - dz) == pytest.approx(before * 900.0 / 1200.0, rel=1e-9)


def test_the_gates_no_esl_or_the_driver_tilting_means_no_reduction():
    plant = FlowSharingLoader()
    lim = FlowRatioLimiter(plant.model.geometry, plant.dt, plant.dead_zone)
    for engaged, overriding in ((False, False), (True, True)):
        for k in range(400):
            t = k * plant.dt
            u1 = lim.step(t, lowering(t), *plant.readings(), engaged=engaged, overriding=overriding, u2=1.0,
                          error=-5 * DEG, rpm=800.0)
            assert u1 == lowering(t)
        assert not lim.limited


def test_settings_are_checked():
    with pytest.raises(ValueError, match="short_off"):
        FlowLimitSettings(short_on=0.1, short_off=0.2)
    with pytest.raises(ValueError, match="tilt_high"):
        FlowLimitSettings(tilt_high=0.97)
    plant = FlowSharingLoader()
    with pytest.raises(ValueError, match="dead zone"):
        FlowRatioLimiter(plant.model.geometry, 0.01, (0.1, 0.2))
    assert math.isfinite(plant.q1_full)
