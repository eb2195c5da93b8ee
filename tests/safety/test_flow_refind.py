"""The re-find after an rpm release (8. in felfw.safety.flow_limit): once an rpm rise has released
the pump's level, a lost supply margin takes the level back only when it is the pump's (the
supply below relief with the tilt spool open, for confirm_s). A margin lost at relief (the relief
valve dumps flow: the tilt's load pressure, not the pump) or with the tilt closed (its load
pressure trapped while the supply drops to the lift's) settles the follow cap instead: the boom
is still slowed, but the pump's limit is released within 1 s of the rpm step (issue 14). Before
a release the readings settle the level as they always did.

The limiter runs on RL-80's config with the boom lowering at 5 deg/s and the tilt keeping level
(dtheta2 = -dtheta1: r_difference 0, the ratio test quiet), so only the supply cap (800 rpm) and
the settling act."""

import math

import pytest

from felfw.safety.flow_limit import FlowLimitSettings, FlowRatioLimiter

from .test_flow_force_limit import rl80  # noqa: F401  (the RL-80 config, geometry, stack and supply)

BAR = 1e5
DT = 0.01
RATE = math.radians(5.0)  # rad/s, the boom lowering and the tilt levelling
STEP_S = 3.0  # the rpm step 800 -> 2000
LEVER = -1.0
# a full bucket at 150 bar with this follow margin: the follow cap at 0.6 of the opening, the 800 rpm
# pump's level at 0.32 and the 2000 rpm pump's at 0.79 (test_flow_follow: the same machine)
FOLLOW_MARGIN = 0.3
NORMAL = (60.0, 150.0, 5.0, 40.0, 3.0)  # bar: ps, p1a, p1b, p2a, p2b, the margin held (ps - p2a = 20 > 8.4)


def readings(stack, kind):
    """(pressures in bar, u2) of a lost margin of this kind; ps - max(p1b, p2a) < 0.6 x margin in each."""
    relief = stack.relief_pressure / BAR
    if kind == "relief":  # the tilt curling a full bucket against relief, supply at relief
        return (relief, 150.0, 0.0, relief - 3.0, 60.0), 0.5
    if kind == "closed":  # ESL's tilt closed, its chamber trapped, the supply at the lift's load
        return (20.0, 100.0, 5.0, 150.0, 70.0), 0.0
    if kind == "starved":  # below relief, the tilt open: the pump does not hold the margin
        return (102.0, 150.0, 0.0, 100.0, 30.0), 0.5
    return NORMAL, 0.5


def lowering(rl80, kind, since_s, until_s=math.inf, end_s=5.0):
    """Step the limiter: 800 rpm until STEP_S, then 2000; the readings of `kind` from since_s to
    until_s (s), else normal. Per tick (t, u1, short_limiting, follow_limiting, level)."""
    cfg, geometry, stack, supply = rl80
    lim = FlowRatioLimiter(geometry, DT, tuple(cfg.hydraulics.dead_zone_normalised_current),
                           FlowLimitSettings(follow_margin=FOLLOW_MARGIN), margin_low=0.6 * stack.margin, supply=supply,
                           tilt_dead_zone=tuple(cfg.hydraulics.dead_zone_normalised_current))
    th1, th2 = math.radians(110.0), math.radians(10.0)
    out = []
    for k in range(int(round(end_s / DT))):
        t = k * DT
        p, u2 = readings(stack, kind if since_s <= t < until_s else "normal")
        u1 = lim.step(t, LEVER, th1, th2, engaged=True, u2=u2, error=0.0, rpm=800.0 if t < STEP_S else 2000.0,
                      pressures=tuple(x * BAR for x in p))
        out.append((t, u1, lim.short_limiting, lim.follow_limiting, lim.level))
        th1 -= RATE * DT
        th2 += RATE * DT
    return lim, out


def at(out, t):
    return out[int(round(t / DT))]


def test_the_pump_level_binds_at_800_rpm_and_a_lost_margin_settles_it_there(rl80):
    _, quiet = lowering(rl80, "normal", 0.0)
    assert at(quiet, 2.9)[2] and abs(at(quiet, 2.9)[1]) < 0.7  # the 800 rpm pump's level holds the lever
    _, relief = lowering(rl80, "relief", 1.0)
    # before a release nothing changed: the reading at relief settles the pump's level (3.)
    assert at(relief, 2.9)[2] and not at(relief, 2.9)[3]
    assert abs(at(relief, 2.9)[1]) < 0.8 * abs(at(quiet, 2.9)[1])


@pytest.mark.parametrize("kind", ["relief", "closed"])
def test_after_the_release_a_margin_not_the_pumps_settles_the_follow_cap(rl80, kind):
    """The reading lasts across the rpm step (RL-80 machine 5 of the fleet: its full bucket's tilt
    at relief at both rpm): the pump's limit is released within 1 s, the boom still slowed."""
    lim, out = lowering(rl80, kind, 1.0)
    after = [r for r in out if r[0] >= STEP_S]
    free = next(r[0] for r in after if not r[2])
    assert free - STEP_S < 1.0  # the pump's limit released within 1 s of the step
    assert not any(r[2] for r in after if r[0] >= free)  # and not taken back by the load's readings
    assert lim.releases == 1
    assert all(r[3] for r in after if r[0] >= free + 0.1)  # the follow cap holds the lever instead
    # and keeps settling while the margin stays lost: the boom slows as the level would have made it
    u_free, u_end = abs(at(out, free + 0.1)[1]), abs(out[-1][1])
    assert u_end < 0.8 * u_free


def test_after_the_release_a_pump_starved_supply_takes_the_level_back(rl80):
    cfg, geometry, stack, supply = rl80
    lim, out = lowering(rl80, "starved", 4.0)
    assert not at(out, 3.95)[2]  # released before the starving
    assert at(out, 4.0 + 0.1 + 0.05)[2]  # taken back within confirm_s (0.1 s) and a tick
    assert lim.saturation_level is not None and abs(lim.saturation_level) < abs(LEVER)


def test_a_starved_blip_shorter_than_confirm_s_does_not_take_the_level_back(rl80):
    _, out = lowering(rl80, "starved", 4.0, 4.05)
    assert not any(r[2] for r in out if r[0] >= 4.0)
