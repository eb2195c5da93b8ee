"""The tick's shortcuts give the bits of the calls they stand for (issue 17): ESL's tick asks the
valve's rate gains, the levers and chamber a's volume once and hands them on; each shortcut must
return exactly (==, not approx) what the general call returns, over both loaders' working ranges,
their end stops and both signs of every rate."""

import math

import numpy as np
import pytest

from felfw.config import load_config
from felfw.control.feedforward import FlowRatioFeedForward
from felfw.control.valve import TiltValveMap
from felfw.model import LoaderModel

LOADERS = [("RL-80", "bucket-200"), ("RL-60", "pallet-fork")]


def model(loader, implement):
    return LoaderModel.from_config(load_config(loader=loader, implement=implement))


def angles(lo, hi, n=41):
    return [float(a) for a in np.linspace(lo, hi, n)]


@pytest.mark.parametrize("loader,implement", LOADERS)
def test_chamber_a_volume_of_one_angle_is_the_pair_of_its_position(loader, implement):
    m = model(loader, implement)
    for cyl, (lo, hi) in ((m.lift, m.boom_range), (m.tilt, m.tool_range)):
        for a in angles(lo, hi):
            assert cyl.volume_a(a) == cyl.chamber_volumes(cyl.position(a))[0]
        # a physical figure, so a wrong chamber cannot pass: at full retraction V_a is the dead
        # volume plus the piston side's nothing (lift) or the rod side's full stroke (tilt)
        full = cyl.area_rod_side * cyl.stroke if not cyl.a_is_piston else 0.0
        assert cyl.volume_a(cyl.angle_retracted) == pytest.approx(cyl.dead_volume + full, rel=1e-9)


@pytest.mark.parametrize("loader,implement", LOADERS)
def test_feed_forward_rate_and_flow_ratio_from_the_levers_at_hand(loader, implement):
    m = model(loader, implement)
    ff = FlowRatioFeedForward(m.geometry, gain=0.8)
    for th1 in angles(*m.boom_range, 9):
        for th2 in angles(*m.tool_range, 9):
            ratio = m.geometry.required_flow_ratio(th1, th2)
            assert ratio == m.geometry.flow_ratio_at(m.lift.lever(th1), m.tilt.lever(th2))
            assert ratio == -(m.tilt.area_a / m.lift.area_b) * m.tilt.lever(th2) / m.lift.lever(th1)
            for w in (-0.3, -0.0, 0.0, 1e-9, 0.3):
                f = ff.flows(th1, th2, w)
                assert ff.rate(th1, th2, w) == 0.8 * f.tilt_rate
                if w < 0.0:
                    assert f.ratio == ratio
    # the record is the record: named fields, a tuple of four
    f = ff.flows(1.2, 0.1, -0.2)
    assert type(f).__name__ == "EslFlows" and len(f) == 4 and f.tilt_rate == f[3]


def test_valve_map_at_given_gains_is_the_map_at_the_angle():
    m = model("RL-80", "bucket-200")
    for compensate in (True, False):
        valve = TiltValveMap(m.tilt.lever, 0.12, 0.09, (-0.22, 0.25), compensate_dead_zone=compensate)
        valve.scale_in, valve.scale_out = 1.0, 1.7
        for th2 in angles(*m.tool_range, 13):
            g_in, g_out = valve.rate_gains(th2)
            for rate in (-5.0, -0.3, -1e-4, -0.0, 0.0, 1e-4, 0.3, 5.0, math.nan):
                u = valve.command(rate, th2)
                assert u == valve.command_at(rate, g_in, g_out) or (u != u and rate != rate)
            for u in (-1.0, -0.5, -0.22, -0.1, 0.0, 0.1, 0.25, 0.6, 1.0):
                assert valve.rate_of_current(u, th2) == valve.rate_at(u, g_in, g_out)
