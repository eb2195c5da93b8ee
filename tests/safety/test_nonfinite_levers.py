"""A joystick reading that is not finite (NaN, +-inf) is a neutral lever on every path to a valve:
the flow limiter's boom lever (u1), core.manual's sections and ESL's tilt lever share
felfw.control.valve.lever_position. A conditional clamp had sent a NaN boom lever to -1: a full
lowering of the boom, a tonne over the driver's head, that nobody asked for."""

from __future__ import annotations

import math

import pytest

from felfw.control.valve import lever_position
from felfw.safety.flow_limit import FlowRatioLimiter

from .kinematic_plant import DEG, FlowSharingLoader
from .test_flow_limiter import drive

NOT_FINITE = [math.nan, math.inf, -math.inf]


def test_the_lever_is_clamped_to_its_range_and_not_finite_is_neutral():
    assert [lever_position(x) for x in (0.5, -0.25, 1.0, -1.0, 1.3, -7.0, 0.0)] == [0.5, -0.25, 1.0, -1.0, 1.0, -1.0, 0.0]
    assert math.copysign(1.0, lever_position(-0.0)) == -1.0  # the reading itself inside the range
    assert [lever_position(x) for x in NOT_FINITE] == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("bad", NOT_FINITE, ids=["nan", "inf", "-inf"])
def test_a_non_finite_boom_lever_gives_the_lift_section_neutral(bad):
    # ESL engaged while the boom lowers at full lever; one tick reads the lever as `bad`
    plant = FlowSharingLoader()
    kin = plant.model.kinematics
    lim = FlowRatioLimiter(plant.model.geometry, plant.dt, plant.dead_zone)
    th1 = 120 * DEG
    for k in range(100):
        u1 = lim.step(k * plant.dt, -1.0, th1 - 0.1 * DEG * k, kin.theta2_for_gamma(0.0, th1 - 0.1 * DEG * k), engaged=True)
    assert u1 < -0.5  # it was lowering
    u1 = lim.step(100 * plant.dt, bad, th1 - 10 * DEG, kin.theta2_for_gamma(0.0, th1 - 10 * DEG), engaged=True)
    assert u1 == 0.0
    # not engaged (no levelling to protect): the lever passes as it is, and a non-finite one is neutral
    assert lim.step(101 * plant.dt, bad, None, None, engaged=False) == 0.0
    assert lim.step(102 * plant.dt, 0.4, None, None, engaged=False) == 0.4


def test_a_lever_that_reads_nan_for_a_while_stops_the_lift_then_the_driver_has_it_again():
    # the closed loop of the limiter's tests: full lowering, the lever NaN from 3 to 3.5 s
    def lever(t):
        return math.nan if 3.0 <= t < 3.5 else -1.0

    _, _, rows = drive(lambda t: 2000.0, duration_s=5.0, lever=lever)
    t, u1 = rows[:, 0], rows[:, 2]
    bad = (t >= 3.0) & (t < 3.5)
    assert (u1[bad] == 0.0).all()
    assert (u1[(t > 1.0) & (t < 3.0)] < -0.9).all() and (u1[t > 3.6] < -0.9).all()


def test_core_manual_sends_a_non_finite_lever_as_neutral():
    from felfw.config import load_config
    from felfw.scheduler import Scheduler

    cfg = load_config(overrides={
        "bus": {"enabled": False},
        "plugins": {"joy": {"type": "core.constant", "params": {"signal": "joy_boom", "value": 0.3}},
                    "manual": {"type": "core.manual", "params": {"sections": ["boom"]}}}})
    sched = Scheduler(cfg)
    sched.start()
    try:
        out = []
        for k, v in enumerate([0.3, math.nan, math.inf, -math.inf, 1.5, -0.3]):
            joy = sched.slots["joy"].plugin
            joy.params.value = v  # the lever as the source read it this tick
            sched.step(k)
            out.append(sched.signals["u1"].value)
    finally:
        sched.stop()
    assert out == [0.3, 0.0, 0.0, 0.0, 1.0, -0.3]
