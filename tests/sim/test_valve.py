"""Valve-stack pieces: the regularised orifice, the spool lag and dead zone, the compensator and priority."""

from __future__ import annotations

import math

import numpy as np
import pytest

from felfw.config import load_config
from sim.hydraulics import BAR, HydraulicsParams
from sim.valve import LAMINAR_DP_PA, Spool, ValveStack, orifice


@pytest.fixture
def hyd():
    return HydraulicsParams.from_section(load_config().section_dict("hydraulics"))


def test_orifice_is_sqrt_above_one_bar_and_finite_slope_at_zero():
    k = 3.9e-7
    for dp in (1 * BAR, 14 * BAR, 150 * BAR):
        q, _ = orifice(k, dp)
        assert q == pytest.approx(k * math.sqrt(dp), rel=0.003)
        assert orifice(k, -dp)[0] == pytest.approx(-q)
    # the derivative is the derivative of q, and bounded at 0 by k / sqrt(dp_laminar)
    for dp in (-3e5, -2e3, 0.0, 5e3, 4e5):
        eps = 1.0
        numeric = (orifice(k, dp + eps)[0] - orifice(k, dp - eps)[0]) / (2 * eps)
        assert orifice(k, dp)[1] == pytest.approx(numeric, rel=1e-5)
    assert orifice(k, 0.0)[1] == pytest.approx(k / math.sqrt(LAMINAR_DP_PA))


def test_spool_dead_zone_and_lag(hyd):
    sp = Spool(hyd)
    lo, hi = hyd.dead_zone
    assert sp.opening(hi) == 0.0 and sp.opening(lo) == 0.0 and sp.opening(0.0) == 0.0
    assert sp.opening(1.0) == pytest.approx(1.0) and sp.opening(-1.0) == pytest.approx(-1.0)
    assert sp.opening(0.5 * (hi + 1.0)) == pytest.approx(0.5)
    assert sp.opening(0.5 * (lo - 1.0)) == pytest.approx(-0.5)
    # one time constant after a step the spool has 63 % of the way
    for _ in range(40):
        sp.advance(1.0, 0.001)
    assert sp.position == pytest.approx(1.0 - math.exp(-0.040 / hyd.spool_time_constant), rel=1e-9)
    sp.advance(3.0, 10.0)
    assert sp.position == pytest.approx(hyd.command_range[1])  # the command is clamped to its range


def test_compensator_supply_pressure_and_relief(hyd):
    v = ValveStack(hyd)
    q_pump = hyd.pump_flow(2000)
    v.flows(0.0, 0.0, 50 * BAR, 2 * BAR, 30 * BAR, 2 * BAR, q_pump)
    assert v.ps == pytest.approx(hyd.p_tank + hyd.compensator_margin)  # standby
    v.flows(0.0, 0.5, 50 * BAR, 2 * BAR, 80 * BAR, 2 * BAR, q_pump)
    assert v.ps == pytest.approx(80 * BAR + hyd.compensator_margin)
    q = v.flows(0.0, 0.5, 50 * BAR, 2 * BAR, 185 * BAR, 2 * BAR, q_pump)
    assert v.ps == pytest.approx(hyd.p_relief)
    assert q[2] == pytest.approx(hyd.c_supply_a * 0.5 * math.sqrt(5 * BAR), rel=0.01)
    q = v.flows(0.0, 0.5, 50 * BAR, 2 * BAR, 195 * BAR, 2 * BAR, q_pump)
    assert q[2] == 0.0  # the load-check valve: no flow back into the supply


def test_neutral_spools_seal_the_chambers(hyd):
    v = ValveStack(hyd)
    q = v.flows(0.0, 0.0, 150 * BAR, 0.0, 120 * BAR, 1 * BAR, hyd.pump_flow(2200))
    assert q[:4] == (0.0, 0.0, 0.0, 0.0)
    assert v.q_bypass == pytest.approx(hyd.pump_flow(2200))


def test_priority_lift_first_tilt_gets_the_rest(hyd):
    v = ValveStack(hyd)
    q_pump = hyd.pump_flow(1800)
    q = v.flows(-1.0, 1.0, 90 * BAR, 1 * BAR, 60 * BAR, 2 * BAR, q_pump)
    lift_demand = hyd.c_supply_b * math.sqrt(hyd.compensator_margin)
    assert q[1] == pytest.approx(lift_demand, rel=0.001)
    assert q[2] == pytest.approx(q_pump - lift_demand, rel=0.001)
    assert v.tilt_starved
    # a pump smaller than the lift demand: everything to the lift
    q = v.flows(-1.0, 1.0, 90 * BAR, 1 * BAR, 60 * BAR, 2 * BAR, hyd.pump_flow(800))
    assert q[1] == pytest.approx(hyd.pump_flow(800)) and q[2] == 0.0
    # the implicit step's derivatives are those of the flows
    p = np.array([90 * BAR, 1 * BAR, 60 * BAR, 2 * BAR])
    for S1, S2 in ((0.4, -0.3), (-0.3, 0.6)):
        q0 = v.flows(S1, S2, *p, hyd.pump_flow(2200))
        for i in range(4):
            dp = np.zeros(4)
            dp[i] = 10.0
            num = (v.flows(S1, S2, *(p + dp), hyd.pump_flow(2200))[i] - v.flows(S1, S2, *(p - dp), hyd.pump_flow(2200))[i]) / 20.0
            assert q0[4 + i] == pytest.approx(num, rel=1e-4, abs=1e-15)
