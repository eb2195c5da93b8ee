"""The tilt's force limit in the limiter's supply cap: curling a full bucket while lowering, the
tilt's load pressure nears relief, the compensator can raise the supply no further and the tilt,
fully open, passes less than the margin gives (3.1-3.4 with the cylinder's force balance). The
cap must take it from the measured p2a, p2b. Truth here: the orifice equations solved by
bisection in the test, not the module's closed form."""

import math

import pytest

from felfw.config import load_config
from felfw.control.lift_metering import LiftMetering
from felfw.control.operating_point import ValveStack
from felfw.model import LoaderModel
from felfw.safety.flow_limit import FlowLimitSettings, FlowRatioLimiter, PumpSupply

BAR = 1e5


@pytest.fixture(scope="module")
def rl80():
    cfg = load_config("RL-80", "bucket-200")
    geometry = LoaderModel.from_config(cfg).geometry
    stack = ValveStack.from_section(cfg.section_dict("hydraulics"))
    supply = PumpSupply(stack, LiftMetering.from_stack(stack, geometry.lift))
    return cfg, geometry, stack, supply


def tilt_in_flow_by_bisection(stack, area_a, area_b, force):
    """m^3/s into a at full opening, ps at relief: A_a v = c_in sqrt(relief - p_a), p_b = pt + (A_b v / c_out)^2,
    p_a A_a - p_b A_b = force."""
    pt, relief = stack.tank_pressure, stack.relief_pressure

    def excess(v):  # > 0: the supply pushes more than v through
        p_b = pt + (area_b * v / stack.b_to_tank) ** 2
        p_a = (force + p_b * area_b) / area_a
        return stack.supply_to_a * math.sqrt(max(0.0, relief - p_a)) - area_a * v

    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) > 0 else (lo, mid)
    return area_a * lo


def test_the_force_limited_tilt_flow_falls_as_the_load_pressure_nears_relief(rl80):
    _, geometry, stack, supply = rl80
    a, b = geometry.tilt.area_a, geometry.tilt.area_b
    margin_flow = supply.tilt_full_opening_flow(-1)
    light = 80 * BAR * a  # N: a bucket held at 80 bar, the meter-out side at tank
    assert supply.tilt_force_limited_flow(-1, light, a, b) > margin_flow  # relief is far: the margin limits
    for p_hold in (150, 170, 180, 185):
        force = p_hold * BAR * a
        q = supply.tilt_force_limited_flow(-1, force, a, b)
        truth = tilt_in_flow_by_bisection(stack, a, b, force)
        assert q == pytest.approx(truth, rel=0.02), p_hold
    near = supply.tilt_force_limited_flow(-1, 185 * BAR * a, a, b)
    # within 5 bar of relief (margin ~15 bar) the tilt passes at most sqrt(5/15) of the margin's flow
    assert near < 0.6 * margin_flow
    assert supply.tilt_force_limited_flow(-1, 195 * BAR * a, a, b) == 0.0  # beyond relief: stalled


def run_cap(rl80, p2a_bar):
    """The limiter's level after 0.5 s of a full-lever lowering at 2000 rpm with the tilt held at p2a."""
    cfg, geometry, stack, supply = rl80
    lim = FlowRatioLimiter(geometry, 0.01, tuple(cfg.hydraulics.dead_zone_normalised_current), supply=supply,
                           settings=FlowLimitSettings(tilt_force_limit=True, follow_margin=0.0))  # the force limit alone (off by default)
    th1, th2 = math.radians(100.0), math.radians(20.0)
    pressures = (min(stack.relief_pressure, p2a_bar * BAR + stack.margin), 120 * BAR, 5 * BAR, p2a_bar * BAR, 3 * BAR)
    u1 = 0.0
    for k in range(50):
        u1 = lim.step(k * 0.01, -1.0, th1, th2, engaged=True, u2=0.5, error=0.0, rpm=2000.0, pressures=pressures)
    return lim, u1


def test_the_cap_lowers_the_boom_where_the_tilt_is_force_limited(rl80):
    cfg, geometry, stack, supply = rl80
    free, u_free = run_cap(rl80, 80.0)
    held, u_held = run_cap(rl80, 182.0)
    a, b = geometry.tilt.area_a, geometry.tilt.area_b
    # the cap scales the lift opening with the tilt's flow: the expected ratio from the bisection truth
    q_free = min(supply.tilt_full_opening_flow(-1), tilt_in_flow_by_bisection(stack, a, b, 80 * BAR * a - 3 * BAR * b))
    q_held = tilt_in_flow_by_bisection(stack, a, b, 182 * BAR * a - 3 * BAR * b)
    assert q_held < 0.7 * q_free
    dz = -cfg.hydraulics.dead_zone_normalised_current[0]
    opening = lambda u: max(0.0, (abs(u) - dz) / (1.0 - dz))  # noqa: E731
    assert abs(u_held) < abs(u_free)
    if opening(u_free) < 1.0:  # both capped by the tilt: the openings scale with its flow (a 3x error fails)
        assert opening(u_held) / opening(u_free) == pytest.approx(q_held / q_free, rel=0.15)
    else:
        assert opening(u_held) <= 1.15 * q_held / q_free
