"""The follow cap: the lift's lowering opening is capped where the boom speed the firmware's lift
model predicts needs more than the tilt, fully open, passes (4.4 with the tilt's section at the
compensator's margin). The speed is the supply-fed one, or the meter-out orifice's at the held
piston pressure when the load pulls harder (3.1-3.4); follow_margin is kept on the part the load
drives through the drain only, so an empty bucket, fed by the supply, is not slowed. A lever
below the cap passes untouched; a drain pressure no oil can have (a transducer stuck out of range)
must not make the cap stronger. The cap is the tilt valve's capacity, not the pump's: it has its
own state and flag, no saturation level, and an rpm rise releases only the pump's level."""

import math

import pytest

from felfw.control.feedforward import FlowRatioFeedForward
from felfw.safety.flow_limit import FlowLimitSettings, FlowRatioLimiter

from .test_flow_force_limit import rl80  # noqa: F401  (the RL-80 config, geometry, stack and supply)

BAR = 1e5
TH1, TH2 = math.radians(100.0), math.radians(20.0)
RPM = 2000.0
MARGIN = 0.6  # the fleets' figure (docs/safety.md); off by default until the payload calibration is re-measured


def lowered(rl80, joy, p1a_bar, margin):
    """u1 after 0.5 s of lowering at lever joy with the piston side held at p1a_bar, ESL keeping up."""
    cfg, geometry, stack, supply = rl80
    lim = FlowRatioLimiter(geometry, 0.01, tuple(cfg.hydraulics.dead_zone_normalised_current), supply=supply,
                           settings=FlowLimitSettings(follow_margin=margin))
    pressures = (60 * BAR, p1a_bar * BAR, 5 * BAR, 40 * BAR, 3 * BAR)
    u1 = 0.0
    for k in range(50):
        u1 = lim.step(k * 0.01, joy, TH1, TH2, engaged=True, u2=0.5, error=0.0, rpm=RPM, pressures=pressures)
    return u1


def follow_opening(rl80, p1a_bar, margin):
    """The lift opening (beyond the dead zone) at which the tilt, fully open, just follows the
    predicted boom: fed = c_b sqrt(margin) / A_b (3.3), drained = (a_to_tank / A_a) sqrt(p1a - pt)
    (3.2), v = fed + max(0, drained - fed) / (1 - margin); the tilt's need r_ref A_1b S v (4.4),
    its flow c_in sqrt(margin) (3.1)."""
    cfg, geometry, stack, supply = rl80
    lift = geometry.lift
    fed = supply.lift.supply_to_b * math.sqrt(stack.margin) / lift.area_b
    drained = stack.a_to_tank * math.sqrt(max(0.0, p1a_bar * BAR - stack.tank_pressure)) / lift.area_a
    v = fed + max(0.0, drained - fed) / (1.0 - margin)
    ratio = FlowRatioFeedForward(geometry).flows(TH1, TH2, -math.radians(2.0)).ratio
    tilt = stack.supply_to_a * math.sqrt(stack.margin)
    return tilt / (ratio * lift.area_b * v)


def opening(rl80, u):
    dz = -rl80[0].hydraulics.dead_zone_normalised_current[0]
    return max(0.0, (abs(u) - dz) / (1.0 - dz))


def magnitude(rl80, s):
    dz = -rl80[0].hydraulics.dead_zone_normalised_current[0]
    return dz + s * (1.0 - dz)


def test_the_cap_binds_where_the_predicted_boom_outruns_the_tilt_and_not_below(rl80):
    margin = MARGIN
    assert lowered(rl80, -1.0, 150.0, FlowLimitSettings().follow_margin) == lowered(rl80, -1.0, 150.0, 0.0)  # off by default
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


def test_an_empty_bucket_fed_by_the_supply_is_not_slowed_and_a_light_load_by_its_pull(rl80):
    # 40 bar: below the pressure where the drain passes more than the supply fills (~45 bar on RL-80)
    cfg, geometry, stack, supply = rl80
    assert abs(supply.lift.drained_speed(-1.0, 40 * BAR)) < abs(supply.lift.supply_fed_speed(-1.0))
    assert follow_opening(rl80, 40.0, MARGIN) > 1.2  # the tilt follows the full lever with room to spare
    # the lever gets exactly what it gets without the margin (at 2000 rpm the pump's level, 0.93)
    assert lowered(rl80, -1.0, 40.0, MARGIN) == lowered(rl80, -1.0, 40.0, 0.0)
    # a half load (60 bar, the drain 19 % faster than the supply) gets the margin on its pull only
    light = opening(rl80, lowered(rl80, -1.0, 60.0, MARGIN))
    assert light == pytest.approx(follow_opening(rl80, 60.0, MARGIN), rel=0.03)
    # the old margin, kept on the tilt's whole flow, capped it to (1 - margin) of the bare cap
    assert light > 1.5 * (1.0 - MARGIN) * follow_opening(rl80, 60.0, 0.0)


def test_an_rpm_rise_releases_the_pump_level_and_leaves_the_follow_cap(rl80):
    """800 rpm: the pump's level binds (below the follow cap); 2000 rpm: it is released, the
    saturation level stays what the pump set, and the follow cap (the tilt valve) holds."""
    cfg, geometry, stack, supply = rl80
    lim = FlowRatioLimiter(geometry, 0.01, tuple(cfg.hydraulics.dead_zone_normalised_current), supply=supply,
                           settings=FlowLimitSettings(follow_margin=MARGIN))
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
    assert at_800 < 0.8 * follow_opening(rl80, 150.0, MARGIN)  # the pump (22.9 L/min) is the tighter limit there
    assert lim.releases == 1 and not lim.short_limiting and lim.follow_limiting
    # the saturation level is the pump's (at 2000 rpm a full lever with a full bucket is still a
    # little short: pump / (lift + levelling tilt) = 0.79 of the opening), not the follow cap
    assert abs(lim.saturation_level) > abs(sat) and opening(rl80, lim.saturation_level) > 1.3 * opening(rl80, u[-1])
    assert opening(rl80, u[-1]) == pytest.approx(follow_opening(rl80, 150.0, MARGIN), rel=0.03)
