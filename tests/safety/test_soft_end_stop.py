"""The lift's end-position damping (felfw.safety.soft_end_stop, docs/esl.md "Soft end stops"):
the ramp on u1 by itself, and RL-60 + pallet-fork machine 1 lifting a full fork fast to the top,
where the boom hitting its stop at full speed set the fleet's levelling peak (issue 14)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from felfw.cli.common import load
from felfw.model import LoaderModel
from felfw.safety.soft_end_stop import SoftEndStop

from plugins.flow_limit import FlowLimit

DEFAULTS = FlowLimit.Params.model_fields
BAND, CREEP = math.radians(DEFAULTS["soft_stop_band_deg"].default), DEFAULTS["soft_stop_creep"].default


@pytest.fixture(scope="module")
def rl60():
    cfg = load("RL-60", "pallet-fork")
    lift = LoaderModel.from_config(cfg).geometry.lift
    return lift, tuple(cfg.hydraulics.dead_zone_normalised_current)


def test_the_ramp_slows_the_lift_towards_each_stop_only(rl60):
    lift, (bl, br) = rl60
    soft = SoftEndStop(lift, (bl, br), BAND, CREEP)
    lo, hi = lift.angle_min, lift.angle_max
    middle = 0.5 * (lo + hi)
    assert soft.limit(1.0, middle) == 1.0 and soft.limit(-1.0, middle) == -1.0
    # half the band from the top: the opening beyond the dead zone halfway between full and creep
    assert soft.limit(1.0, hi - 0.5 * BAND) == pytest.approx(br + CREEP + 0.5 * (1.0 - br - CREEP))
    # at (or past) the stop the creep is left, so the boom still arrives
    assert soft.limit(1.0, hi) == pytest.approx(br + CREEP)
    assert soft.limit(1.0, hi + 0.01) == pytest.approx(br + CREEP)
    # lowering away from the top is the driver's; lowering onto the bottom stop is ramped too
    assert soft.limit(-1.0, hi) == -1.0
    assert soft.limit(-1.0, lo) == pytest.approx(bl - CREEP)
    # a command within the creep opening, neutral and an unknown angle pass untouched
    assert soft.limit(br + 0.5 * CREEP, hi) == br + 0.5 * CREEP
    assert soft.limit(0.0, hi) == 0.0
    assert soft.limit(1.0, math.nan) == 1.0 and soft.limit(1.0, None) == 1.0
    # a reading farther past the stop than the band is the sensor's fault, not the boom's position
    # (fault-theta1-out-of-range reads 216 deg): the driver's lift is not slowed to a creep by it
    assert soft.limit(1.0, hi + 1.5 * BAND) == 1.0 and soft.limit(-1.0, lo - 1.5 * BAND) == -1.0


def test_the_free_range_short_cut_gives_what_the_distance_to_the_stop_gives(rl60):
    """limit() returns the command without computing the distance far from both stops; the
    ramp computed through the end-stop guard gives the same command, bit for bit, there and on
    both sides of the short cut's edges (a few ulps either way)."""
    lift, dz = rl60
    soft = SoftEndStop(lift, dz, BAND, CREEP)
    lo, hi = lift.angle_min, lift.angle_max
    edges = [lo + BAND, hi - BAND, *soft._free]
    angles = [a for e in edges for a in (e, *(math.nextafter(e, k) for k in (-math.inf, math.inf)))]
    angles += list(np.linspace(lo - 0.05, hi + 0.05, 401).tolist())
    for u in np.linspace(-1.0, 1.0, 41).tolist():
        for a in angles:
            d = soft.guard.distance(a, u > 0.0)  # what limit() computes outside the short cut
            ramp = min(1.0, max(0.0, d / BAND))
            edge = dz[1] if u > 0.0 else -dz[0]
            opening = abs(u) - edge
            if u == 0.0 or d < -BAND or ramp >= 1.0 or opening <= CREEP:
                want = u
            else:
                want = math.copysign(edge + CREEP + (opening - CREEP) * ramp, u)
            assert soft.limit(u, a) == want, (u, a)
    # the short cut covers the free range of the stroke, all but the two bands (and its room)
    assert soft._free[0] - lo == pytest.approx(BAND) and hi - soft._free[1] == pytest.approx(BAND)


def test_the_ramp_only_ever_lowers_the_command(rl60):
    lift, dz = rl60
    soft = SoftEndStop(lift, dz, BAND, CREEP)
    angles = np.linspace(lift.angle_min - 0.05, lift.angle_max + 0.05, 301)
    for u in np.linspace(-1.0, 1.0, 81):
        for a in angles:
            v = soft.limit(float(u), float(a))
            assert abs(v) <= abs(u) + 1e-12 and v * u >= 0.0


def test_a_bad_creep_is_refused(rl60):
    lift, dz = rl60
    with pytest.raises(ValueError, match="creep"):
        SoftEndStop(lift, dz, BAND, 1.0)


def lift_fast_full(soft_stop: bool):
    from felfw.cli.esl import RECORD, _tool_free, controller_plugins, esl_cell_metrics
    from felfw.runtime import run_stepped
    from sim.batch import dealer_calibration
    from sim.machine import draw
    from sim.runs import sim_config
    from sim.scenario import load_scenario

    loader, implement, machine = "RL-60", "pallet-fork", 1
    cal = dealer_calibration(loader, implement, machine)
    controllers = controller_plugins("proposed", flow_limit=True)
    controllers["flow_limit"]["params"] = {} if soft_stop else {"soft_stop": False}  # on by default
    cfg = sim_config(loader, implement, "lift-fast", payload="full", machine=machine, calibration=cal, controllers=controllers)
    r = run_stepped(cfg, load_scenario("lift-fast").duration_s, record=list(RECORD))
    nominal = load(loader, implement)
    m = esl_cell_metrics(r.t, r.trace, _tool_free(nominal, None), draw(loader, implement, machine, cfg=nominal), cal)
    hi = LoaderModel.from_config(nominal).boom_range[1]
    last_degree = r.trace["theta1_true"] >= hi - math.radians(1.0)
    return m["peak_error_deg"], float(np.degrees(np.abs(r.trace["theta1_dot_true"][last_degree]).max()))


def test_the_boom_arrives_at_its_upper_stop_slowly_and_the_fork_stays_level():
    peak, arrival = lift_fast_full(True)
    # measured 2026-12-24: without the soft stop the boom enters its last degree at 14.5 deg/s and
    # the levelling peak is 3.14 deg (the fork swinging on the tilt's oil spring through the stop's
    # shock); with it 2.3 deg/s and 1.68 deg
    assert arrival < 4.0
    assert peak < 2.2
