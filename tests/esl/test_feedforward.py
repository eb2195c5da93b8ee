"""Feed-forward through the required flow ratio (eq. 4.1-4.4) on the reference loaders."""

import math

import numpy as np
import pytest

from felfw.config import load_config
from felfw.control.feedforward import FlowRatioFeedForward
from felfw.control.self_levelling import ModeSchedule, SelfLevelling
from felfw.control.tilt_controllers import ProposedController, ProposedGains
from felfw.model import LoaderModel

from .plant312 import Plant312, boom_profile, nominal_valve, run_loop


def model(loader, implement):
    return LoaderModel.from_config(load_config(loader=loader, implement=implement))


@pytest.mark.parametrize("loader,implement", [("RL-80", "bucket-200"), ("RL-60", "pallet-fork")])
def test_flow_ratio_feed_forward_is_the_levelling_condition(loader, implement):
    # through the cylinder flows and areas (4.2-4.4) the tilt rate must come out as
    # dtheta2 = -dtheta1 (4.1) at every pose, lowering and lifting
    m = model(loader, implement)
    ff = FlowRatioFeedForward(m.geometry)
    lo1, hi1 = m.boom_range
    lo2, hi2 = m.tool_range
    for th1 in np.linspace(lo1, hi1, 7):
        for th2 in np.linspace(lo2, hi2, 7):
            for w in (-0.2, 0.2):
                f = ff.flows(th1, th2, w)
                assert f.tilt_rate == pytest.approx(-w, rel=1e-12)
                assert f.lift_m3_per_s > 0 and f.tilt_m3_per_s > 0
    # eq. 4.4 is what felfw.model gives, and it is the tilt / lift flow of a lowering
    f = ff.flows(1.6, 0.0, -0.1)
    assert f.ratio == pytest.approx(m.geometry.required_flow_ratio(1.6, 0.0))
    assert f.tilt_m3_per_s / f.lift_m3_per_s == pytest.approx(f.ratio)


def test_feed_forward_cuts_the_lowering_transient():
    m = model("RL-80", "bucket-200")

    def peak(with_ff):
        law = ProposedController(0.01, ProposedGains(), 0.04)
        sched = ModeSchedule(lowering="proposed", lifting="proposed", stationary="proposed")
        ff = FlowRatioFeedForward(m.geometry) if with_ff else None
        esl = SelfLevelling({"proposed": law}, sched, nominal_valve(0.25 / 0.7, 0.6 / 0.7), 0.01, feedforward=ff)
        res = run_loop(esl, Plant312(), lambda t: boom_profile(t, -0.15))
        return np.abs(res.window(0, 9)).max()

    without, with_ff = peak(False), peak(True)
    assert math.degrees(without) > 0.4
    assert with_ff < 0.5 * without
