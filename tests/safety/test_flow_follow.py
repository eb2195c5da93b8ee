"""The follow cap: the lift's lowering opening is capped where the boom speed the firmware's lift
model predicts (the meter-out orifice at the held piston pressure, 3.1-3.4) needs more than
(1 - follow_margin w) of what the tilt, fully open, passes (4.4 with the tilt's section at the
compensator's margin); w grows with the load on the boom (BoomLoad, from the holding pressure:
0 up to follow_load_from of full scale, 1 at full scale), so an empty or light lowering keeps the
bare cap. A lever below the cap passes untouched; a drain pressure no oil can have (a transducer
stuck out of range) must not make the cap stronger. The cap is the tilt valve's capacity, not
the pump's: it has its own state and flag, no saturation level, and an rpm rise releases only
the pump's level."""

import math

import numpy as np
import pytest

from felfw.control.feedforward import FlowRatioFeedForward
from felfw.model import LoaderModel
from felfw.safety.flow_limit import BoomLoad, FlowLimitSettings, FlowRatioLimiter

from .test_flow_force_limit import rl80  # noqa: F401  (the RL-80 config, geometry, stack and supply)

BAR = 1e5
TH1, TH2 = math.radians(100.0), math.radians(20.0)
RPM = 2000.0
MARGIN = 0.65  # the default, from the fleets' sweep (docs/safety.md)


def boom_load(rl80):
    cfg = rl80[0]
    return BoomLoad(LoaderModel.from_config(cfg), cfg.full_scale_kg)


def lowered(rl80, joy, p1a_bar, margin, load=None):
    """u1 after 0.5 s of lowering at lever joy with the piston side held at p1a_bar, ESL keeping up
    (load None: the margin in full whatever the pressure)."""
    cfg, geometry, stack, supply = rl80
    lim = FlowRatioLimiter(geometry, 0.01, tuple(cfg.hydraulics.dead_zone_normalised_current), supply=supply,
                           settings=FlowLimitSettings(follow_margin=margin), load=load)
    pressures = (60 * BAR, p1a_bar * BAR, 5 * BAR, 40 * BAR, 3 * BAR)
    u1 = 0.0
    for k in range(50):
        u1 = lim.step(k * 0.01, joy, TH1, TH2, engaged=True, u2=0.5, error=0.0, rpm=RPM, pressures=pressures)
    return u1


def follow_opening(rl80, p1a_bar, margin):
    """The lift opening (beyond the dead zone) at which the predicted boom needs (1 - margin) of the
    tilt's full-opening flow: x1' = max(c_b sqrt(margin) / A_b, (a_to_tank / A_a) sqrt(p1a - pt))
    at full opening (3.2-3.3), the tilt's need r_ref A_1b S x1' (4.4), its flow c_in sqrt(margin) (3.1)."""
    cfg, geometry, stack, supply = rl80
    lift = geometry.lift
    v_full = max(supply.lift.supply_to_b * math.sqrt(stack.margin) / lift.area_b,
                 stack.a_to_tank * math.sqrt(max(0.0, p1a_bar * BAR - stack.tank_pressure)) / lift.area_a)
    ratio = FlowRatioFeedForward(geometry).flows(TH1, TH2, -math.radians(2.0)).ratio
    tilt = stack.supply_to_a * math.sqrt(stack.margin)
    return (1.0 - margin) * tilt / (ratio * lift.area_b * v_full)


def opening(rl80, u):
    dz = -rl80[0].hydraulics.dead_zone_normalised_current[0]
    return max(0.0, (abs(u) - dz) / (1.0 - dz))


def magnitude(rl80, s):
    dz = -rl80[0].hydraulics.dead_zone_normalised_current[0]
    return dz + s * (1.0 - dz)


def test_the_cap_binds_where_the_predicted_boom_outruns_the_tilt_and_not_below(rl80):
    margin = MARGIN
    assert FlowLimitSettings().follow_margin == MARGIN  # on by default
    s_follow = follow_opening(rl80, 150.0, margin)  # a full bucket held at 150 bar
    assert 0.2 < s_follow < 0.9  # a real cap on a full-lever lowering, not a stop
    # the pump (2000 rpm) feeds lift and tilt beyond this opening: the tilt term is the one that binds
    cfg, geometry, stack, supply = rl80
    assert supply.pump_flow(RPM) / supply.full_opening_flow(-1) > 1.2 * s_follow
    u_full = lowered(rl80, -1.0, 150.0, margin)
    assert opening(rl80, u_full) == pytest.approx(s_follow, rel=0.03)
    bare = opening(rl80, lowered(rl80, -1.0, 150.0, 0.0))
    assert opening(rl80, u_full) < 0.8 * bare  # the margin is what lowered it
    below = -magnitude(rl80, 0.9 * s_follow)  # a lever whose predicted boom the tilt follows with the margin
    assert lowered(rl80, below, 150.0, margin) == below
    above = -magnitude(rl80, 1.3 * s_follow)
    assert opening(rl80, lowered(rl80, above, 150.0, margin)) == pytest.approx(s_follow, rel=0.03)


@pytest.mark.parametrize("p1a_bar", [440.0, -30.0, math.nan])
def test_an_impossible_drain_pressure_gives_no_stronger_cap(rl80, p1a_bar):
    margin = MARGIN
    u = lowered(rl80, -1.0, p1a_bar, margin)
    # the supply-fed speed and no margin: at least the bare cap of a real 150 bar full bucket
    assert opening(rl80, u) >= opening(rl80, lowered(rl80, -1.0, 150.0, 0.0)) - 1e-9
    assert opening(rl80, u) > 2.0 * follow_opening(rl80, 440.0 if p1a_bar == 440.0 else 150.0, margin)


def held_pressure_bar(rl80, payload_kg):
    """p1a (bar) that holds the boom at (TH1, TH2) with the payload, p1b at the tests' 5 bar: the
    static balance through the config's model (eq. 3.16 with no motion)."""
    cfg, geometry, stack, supply = rl80
    g1 = float(LoaderModel.from_config(cfg).static_pressure_torques(TH1, TH2, payload_kg)[0])
    lift = geometry.lift
    return (g1 / float(lift.lever(TH1)) + 5 * BAR * lift.area_b) / lift.area_a / BAR


def test_the_margin_grows_with_the_load_and_leaves_an_empty_or_light_load_the_bare_cap(rl80):
    cfg = rl80[0]
    load = boom_load(rl80)
    fs = cfg.full_scale_kg
    start = FlowLimitSettings().follow_load_from
    for kg in (0.0, start * fs):  # empty and up to follow_load_from: exactly what the lever gets without the margin
        p = held_pressure_bar(rl80, kg)
        assert lowered(rl80, -1.0, p, MARGIN, load) == lowered(rl80, -1.0, p, 0.0, load), kg
    p_full = held_pressure_bar(rl80, fs)
    assert 80.0 < p_full < 150.0  # RL-80's full bucket (1200 kg) at this pose: 99 bar (122 at the top of lower-fast)
    full = opening(rl80, lowered(rl80, -1.0, p_full, MARGIN, load))
    assert full == pytest.approx(follow_opening(rl80, p_full, MARGIN), rel=0.03)  # the margin in full
    # half way from follow_load_from to full scale: half the margin
    mid = 0.5 * (start + 1.0)
    p_mid = held_pressure_bar(rl80, mid * fs)
    s_mid = opening(rl80, lowered(rl80, -1.0, p_mid, MARGIN, load))
    assert s_mid == pytest.approx(follow_opening(rl80, p_mid, 0.5 * MARGIN), rel=0.03)
    assert s_mid > 1.2 * follow_opening(rl80, p_mid, MARGIN)


def test_the_boom_load_reads_the_plants_held_payload(rl80):
    """Truth: the simulated machine (its own masses, pins and friction; sim.machine 0 is the nominal
    one) holding the bucket still before the lowering of lower-fast: its p1a, p1b, angles."""
    from sim.batch import BatchJob, run_job

    load = boom_load(rl80)
    rec = ("p1a", "p1b", "theta1_true", "theta2_true", "joy_boom")
    for name, want in (("empty", 0.0), ("half", 0.5), ("full", 1.0)):
        r = run_job(BatchJob("RL-80", "bucket-200", "lower-fast", payload=name, record=rec))
        k = int(np.argmax(np.abs(r.trace["joy_boom"]) > 0.05)) - 1  # the last still tick
        tr = {c: float(r.trace[c][k]) for c in rec}
        f = load.fraction(tr["theta1_true"], tr["theta2_true"], tr["p1a"], tr["p1b"], rl80[1].lift)
        assert f == pytest.approx(want, abs=0.1), name


def test_an_rpm_rise_releases_the_pump_level_and_leaves_the_follow_cap(rl80):
    """800 rpm: the pump's level binds (below the follow cap); 2000 rpm: it is released, the
    saturation level stays what the pump set, and the follow cap (the tilt valve) holds."""
    cfg, geometry, stack, supply = rl80
    margin = 0.3  # a full bucket at 150 bar: the follow cap at 0.6 of the opening, the 800 rpm pump's level at 0.32
    lim = FlowRatioLimiter(geometry, 0.01, tuple(cfg.hydraulics.dead_zone_normalised_current), supply=supply,
                           settings=FlowLimitSettings(follow_margin=margin))
    pressures = (60 * BAR, 150 * BAR, 5 * BAR, 40 * BAR, 3 * BAR)
    u = []
    for k in range(300):
        rpm = 800.0 if k < 100 else 2000.0
        u.append(lim.step(k * 0.01, -1.0, TH1, TH2, engaged=True, u2=0.5, error=0.0, rpm=rpm, pressures=pressures))
        if k == 99:
            assert lim.short_limiting and not lim.follow_limiting
            at_800 = opening(rl80, u[-1])
            sat = lim.saturation_level
            assert sat == u[-1]
    assert at_800 < 0.8 * follow_opening(rl80, 150.0, margin)  # the pump (22.9 L/min) is the tighter limit there
    assert lim.releases == 1 and not lim.short_limiting and lim.follow_limiting
    # the saturation level is the pump's (at 2000 rpm a full lever with a full bucket is still a
    # little short: pump / (lift + levelling tilt) = 0.79 of the opening), not the follow cap
    assert abs(lim.saturation_level) > abs(sat) and opening(rl80, lim.saturation_level) > 1.3 * opening(rl80, u[-1])
    assert opening(rl80, u[-1]) == pytest.approx(follow_opening(rl80, 150.0, margin), rel=0.03)
