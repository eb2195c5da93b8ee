"""The tick's shortcuts give the bits of the calls they stand for (issue 17): ESL's tick asks the
valve's rate gains, the levers and chamber a's volume once and hands them on; each shortcut must
return exactly (==, not approx) what the general call returns, over both loaders' working ranges,
their end stops and both signs of every rate."""

import math

import numpy as np
import pytest

from felfw.config import load_config
from felfw.control.feedforward import FlowRatioFeedForward
from felfw.control.valve import TiltValveMap, spool_opening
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


def test_the_valve_map_at_the_ticks_gains_is_the_map_at_the_angle():
    """ESL's tick asks the valve's rate gains once and maps both ways with them (command_at,
    rate_at): the same floats as the map written out at the angle from a model of its own (its
    lever h2 = dl2/dtheta2, not the memo the tick's model keeps), the rate's direction picking
    tilt in or out, then Psi's inverse (current) or Psi (spool_opening); and at full opening the
    tilt cylinder moves at the nominal speed by the model's own position of the angle."""
    m = model("RL-80", "bucket-200")
    fresh = LoaderModel(m.loader, m.implement)
    speeds, scales, dead_zone = (0.12, 0.09), (1.0, 1.7), (-0.22, 0.25)
    for compensate in (True, False):
        valve = TiltValveMap(m.tilt.lever, *speeds, dead_zone, compensate_dead_zone=compensate)
        valve.scale_in, valve.scale_out = scales
        for th2 in angles(*m.tool_range, 13):
            arm = abs(fresh.tilt.lever(th2))  # m/rad
            g_in, g_out = speeds[0] * scales[0] / arm, speeds[1] * scales[1] / arm  # rad/s at full opening
            gains = valve.rate_gains(th2)
            assert gains == (g_in, g_out)
            for rate in (-5.0, -0.3, -1e-4, -0.0, 0.0, 1e-4, 0.3, 5.0, math.nan):
                gain = g_in if rate >= 0.0 else g_out
                assert same(valve.command_at(rate, *gains), valve.current(rate / gain))
            for u in (-1.0, -0.5, -0.22, -0.1, 0.0, 0.1, 0.25, 0.6, 1.0, math.nan):
                v = spool_opening(u, *dead_zone)
                assert same(valve.rate_at(u, *gains), v * (g_in if v >= 0.0 else g_out))
            # physical: full opening each way moves the cylinder at its nominal speed (m/s), the
            # slope of the model's position within the central difference's error; beyond full
            # opening the command saturates at it
            h = 1e-6
            for u, speed in ((1.0, speeds[0] * scales[0]), (-1.0, speeds[1] * scales[1])):
                rate = valve.rate_at(u, *gains)
                dx = fresh.tilt.position(th2 + rate * h) - fresh.tilt.position(th2 - rate * h)
                assert abs(dx) / (2 * h) == pytest.approx(speed, rel=1e-6)
                assert valve.command_at(2.0 * rate, *gains) == u


SPECIAL = [-math.inf, -2.0, -1.0, -0.999, -0.3, -1e-300, -0.0, 0.0, 1e-300, 0.3, 0.999, 1.0, 2.0, math.inf, math.nan]


def same(a, b):
    """The same float: value, sign of zero, NaN."""
    return (a != a and b != b) or (a == b and math.copysign(1.0, a) == math.copysign(1.0, b))


def test_the_clamps_spelled_as_conditionals_are_min_and_max():
    # the valve's Psi and current, the tilt supply's band: what min/max gave, for every special float
    # (but current's non-finite: neutral)
    from felfw.control.tilt_supply import TiltSupplySpeed
    from felfw.control.operating_point import ValveStack

    for bl, br in ((-0.22, 0.25), (0.0, 0.0)):
        for u in SPECIAL:
            ref = min(1.0, (u - br) / (1.0 - br)) if u > br else (max(-1.0, (u - bl) / (1.0 + bl)) if u < bl else 0.0)
            assert same(spool_opening(u, bl, br), ref)
    m = model("RL-80", "bucket-200")
    valve = TiltValveMap(m.tilt.lever, 0.12, 0.09, (-0.22, 0.25), compensate_dead_zone=False)
    for v in SPECIAL:  # the finite clamped as min/max; NaN and +-inf neutral (min/max gave NaN -1, a full command)
        assert same(valve.current(v), min(1.0, max(-1.0, v)) if math.isfinite(v) else 0.0)
    cfg = load_config(loader="RL-80", implement="bucket-200")
    stack = ValveStack.from_section(cfg.section_dict("hydraulics"))
    supply = TiltSupplySpeed(stack, m.tilt.area_a, m.tilt.area_b, (0.05, 0.04), 0.01)
    for ps, p2a, p2b in ((200e5, 10e5, 50e5), (30e5, 1e5, 150e5), (100e5, 120e5, 2e5), (math.nan, 5e5, 5e5)):
        scale_out = supply.scale_out
        v_out = supply._speed(stack.supply_to_b, m.tilt.area_b, p2b, stack.a_to_tank, m.tilt.area_a, p2a, ps)
        target = min(3.0, max(1.0, v_out / 0.04))
        assert same(supply.update(ps, p2a, p2b)[1], scale_out + supply.alpha * (target - scale_out))
        pt, drop_in, drop_out = stack.tank_pressure, ps - p2b, p2a - stack.tank_pressure
        meter_in = stack.supply_to_b * math.sqrt(max(0.0, drop_in)) / m.tilt.area_b
        ref = max(meter_in, stack.a_to_tank * math.sqrt(max(0.0, drop_out)) / m.tilt.area_a) if p2b < pt + 3e5 else meter_in
        assert same(v_out, ref)
    # tilt-in not scaled (the default): 1 whatever the pressures, though they would scale it x3
    assert supply.update(300e5, 1e5, 1e5)[0] == 1.0 and supply.scale_in == 1.0


def test_one_model_per_parameter_set_shared_by_the_plugins():
    from felfw.model import loader as loader_module

    cfg = load_config(loader="RL-80", implement="bucket-200")
    a, b = LoaderModel.from_config(cfg), LoaderModel.from_config(load_config(loader="RL-80", implement="bucket-200"))
    assert a is b  # ESL, the flow limiter, the watchdog and payload touch one set of cylinders a tick
    other = LoaderModel.from_config(load_config(loader="RL-80", implement="pallet-fork"))
    assert other is not a and other.implement != a.implement
    # the shared model is the model: the same figures as one built on its own
    own = LoaderModel(a.loader, a.implement)
    for th1 in angles(*a.boom_range, 7):
        assert own.lift.lever(th1) == a.lift.lever(th1) and own.lift.position(th1) == a.lift.position(th1)
    # bounded: a fleet campaign's machines do not pile up
    sections = cfg.section_dict("loader"), cfg.section_dict("implement")
    for k in range(loader_module.SHARED_MODELS + 3):
        lo = dict(sections[0], rated_payload_kg=1000.0 + k)
        LoaderModel.from_sections(lo, sections[1])
    assert len(loader_module._SHARED) == loader_module.SHARED_MODELS
    assert LoaderModel.from_config(cfg) is not a  # pushed out by the newer ones, built again


def test_the_length_memo_is_the_length():
    # the last angle's length is kept (five calls a tick at two angles): any order of angles, ±0
    # and NaN give what the formula gives
    m = model("RL-60", "pallet-fork")
    fresh = LoaderModel(m.loader, m.implement)
    cyl, ref = m.lift, fresh.lift
    seq = angles(*m.boom_range, 5) + [0.0, -0.0, math.nan, math.nan, 1.0, 1.0]
    for a in seq + seq[::-1]:
        formula = math.sqrt(ref._r2 - 2.0 * ref._rr * math.cos(ref.delta + ref.sense * a))
        assert same(cyl.length(a), formula) and same(cyl.position(a), formula - ref.length_retracted)
    for a in seq + seq[::-1]:  # position first: it fills the memo length() reads (the watchdog's order)
        formula = math.sqrt(ref._r2 - 2.0 * ref._rr * math.cos(ref.delta + ref.sense * a))
        assert same(cyl.position(a), formula - ref.length_retracted) and same(cyl.length(a), formula)


@pytest.mark.parametrize("loader,implement", LOADERS)
def test_position_and_lever_of_one_angle_are_position_and_lever(loader, implement):
    # the flow limiter's tick takes both of each cylinder with one trigonometry, from the memos
    # when ESL asked the angle first: the same floats in any order of angles, ±0 and NaN
    m = model(loader, implement)
    fresh = LoaderModel(m.loader, m.implement)
    for cyl, ref, (lo, hi) in ((m.lift, fresh.lift, m.boom_range), (m.tilt, fresh.tilt, m.tool_range)):
        seq = angles(lo, hi, 9) + [lo, -0.0, 0.0, math.nan, hi, hi]
        for a in seq + seq[::-1]:
            x, lever = cyl.position_and_lever(a)
            assert same(x, ref.length(a) - ref.length_retracted)
            assert same(lever, ref._lever(a, math))
            cyl.lever(seq[0])  # the lever's memo moved on alone: both must be recomputed
            assert same(cyl.position_and_lever(a)[1], lever) and same(cyl.position(a), x)
        # physical: the lever is the slope of the position (h1, h2 of loaders.md), within the
        # central difference's error
        mid, h = 0.5 * (lo + hi), 1e-6
        slope = (cyl.position(mid + h) - cyl.position(mid - h)) / (2 * h)
        assert cyl.position_and_lever(mid)[1] == pytest.approx(slope, rel=1e-6)


@pytest.mark.parametrize("loader,implement", LOADERS)
def test_the_lifting_flow_ratio_from_the_levers_is_the_feed_forwards(loader, implement):
    m = model(loader, implement)
    ff = FlowRatioFeedForward(m.geometry)
    for th1 in angles(*m.boom_range, 9):
        for th2 in angles(*m.tool_range, 9):
            l1, l2 = m.lift.lever(th1), m.tilt.lever(th2)
            lifting = m.geometry.lifting_flow_ratio_at(l1, l2)
            assert lifting == ff.flows(th1, th2, 0.3).ratio
            assert ff.flows(th1, th2, -0.3).ratio == m.geometry.flow_ratio_at(l1, l2)
            # 4.4 with the piston sides filling: tilt inflow per lift inflow at dtheta2 = -dtheta1
            q1, q2 = m.lift.area_a * l1 * 0.3, m.tilt.area_b * abs(l2) * 0.3
            assert lifting == pytest.approx(q2 / q1, rel=1e-12) and lifting > 0.0


@pytest.mark.parametrize("loader,implement", LOADERS)
def test_the_boom_gravity_pair_is_g1_of_each_tool(loader, implement):
    from felfw.model import gravity_components

    m = model(loader, implement)
    dyn = m.dynamics
    empty, full = dyn.tool_mass(0.0), dyn.tool_mass(m.full_scale_kg)
    for pitch, roll in ((0.0, 0.0), (0.1, -0.05)):
        gz, gx = gravity_components(pitch, roll)
        for th1 in angles(*m.boom_range, 9) + [-0.0]:
            for th2 in angles(*m.tool_range, 9) + [-0.0]:
                g_empty, g_full = dyn.boom_gravity_pair(th1, th2, empty, full, gz, gx)
                assert same(g_empty, dyn.gravity_in(th1, th2, empty, gz, gx)[0])
                assert same(g_full, dyn.gravity_in(th1, th2, full, gz, gx)[0])
    # arrays take numpy's trigonometry, as gravity_in does; the full-scale payload adds its own
    # weight's moment at the tool's COG: G1 grows with it
    th1, th2 = np.array(angles(*m.boom_range, 5)), np.zeros(5)
    pair = dyn.boom_gravity_pair(th1, th2, empty, full, *gravity_components())
    assert np.array_equal(pair[0], dyn.gravity_in(th1, th2, empty, *gravity_components())[0])
    assert np.all(np.abs(pair[1]) > np.abs(pair[0]))


def test_the_end_stop_guards_clamps_are_min_and_max():
    # ESL's guard on the tilt (felfw.safety.end_stops) with its clamps spelled as conditionals:
    # distance and limit against the min/max/isfinite form, over the range, past both stops, a
    # stroke reading beside the angle or none, infinite and NaN readings, both command signs
    from felfw.safety.end_stops import EndStopGuard

    cfg = load_config(loader="RL-80", implement="bucket-200")
    m = LoaderModel.from_config(cfg)
    dz = tuple(cfg.hydraulics.dead_zone_normalised_current)
    guard = EndStopGuard(m.tilt, dz, math.radians(3.0), math.radians(1.0))
    lo, hi = m.tool_range

    def distance(angle, towards_hi, position):
        stop = hi if towards_hi else lo
        d = (stop - angle) if towards_hi else (angle - stop)
        if position is not None and math.isfinite(position):
            lever = abs(m.tilt.lever(angle))
            if lever > 0.0:
                d = min(d, abs(guard._x_at[stop] - position) / lever)
        return d

    def limit(command, angle, position):
        if command == 0.0:
            return command, 1.0
        d = distance(angle, command > 0.0, position)
        s = min(1.0, max(0.0, (d - guard.clearance) / guard.margin))
        edge = guard.br if command > 0.0 else -guard.bl
        if s >= 1.0 or abs(command) <= edge:
            return command, s
        return math.copysign(edge + (abs(command) - edge) * s, command), s

    near = [lo - 0.1, lo, lo + 0.01, lo + 0.05, 0.5 * (lo + hi), hi - 0.05, hi - 0.01, hi, hi + 0.1]
    for angle in near:
        x = m.tilt.position(angle)
        for position in (None, x, x + 0.01, x - 0.01, math.inf, -math.inf, math.nan):
            for towards_hi in (True, False):
                assert same(guard.distance(angle, towards_hi, position), distance(angle, towards_hi, position))
            for command in (-1.0, -0.5, -0.1, -0.0, 0.0, 0.1, 0.5, 1.0):
                u, s = limit(command, angle, position)
                assert same(guard.limit(command, angle, position), u) and same(guard.scale, s)
    # a physical figure: 2 deg before the upper stop is 1 deg beyond the 1 deg clearance, a third
    # of the 3 deg margin, so a full command keeps a third of its opening beyond the dead zone
    edge = guard.br
    assert guard.limit(1.0, hi - math.radians(2.0)) == pytest.approx(edge + (1.0 - edge) / 3.0, rel=1e-9)

def test_the_kept_zoh_map_is_the_map():
    # felfw.control.discrete keeps the maps by (a, b, dt) exactly: the same bits as expm's, and a
    # caller's change to its copy never reaches the next caller
    from scipy.linalg import expm

    from felfw.control import discrete

    w, dt = 17.3, 0.01
    a, b = [[-2.0 * w, 1.0], [-w * w, 0.0]], [[2.0 * w, 1.0], [w * w, 0.0]]
    block = np.zeros((4, 4))
    block[:2, :2], block[:2, 2:] = a, b
    e = expm(block * dt)
    for _ in range(2):
        ad, bd = discrete.zoh(a, b, dt)
        assert np.array_equal(ad, e[:2, :2]) and np.array_equal(bd, e[:2, 2:])
        ad[0, 0] = bd[1, 1] = math.nan
    # the exact map of the observer: its double pole at -w, z = exp(-w dt) (trace of Ad = 2 z)
    assert np.trace(discrete.zoh(a, b, dt)[0]) == pytest.approx(2.0 * math.exp(-w * dt), rel=1e-12)
    assert not np.array_equal(discrete.zoh(a, b, 0.02)[0], ad)  # another dt, another map


def test_the_engage_tick_retunes_to_its_row_without_discretising(monkeypatch):
    # at engage ESL picks the tuning row of the load it holds (empty bucket: the lightest) and retunes
    # its observers to it; their maps were made at configure, so that tick runs no scipy expm (it cost
    # 0.1-20 ms there, a tick overrun at 100 Hz)
    from felfw.control import discrete
    from felfw.runtime import run

    cfg = load_config("RL-80", "bucket-200", files=["sim"], overrides={
        "bus": {"enabled": False}, "plugins": {"plant": {"params": {"scenario": "lift-medium", "payload": "empty"}}}})
    expms, box = [], {}

    def started(sched):
        box["esl"] = sched.slots["esl"].plugin
        real = discrete.expm
        monkeypatch.setattr(discrete, "expm", lambda m: expms.append(m.shape) or real(m))

    run(cfg, 1.0, bus=False, on_started=started)  # lift-medium engages ESL at 0.5 s
    esl = box["esl"]
    full_scale = esl.rows[-1][1]
    assert esl.esl.engaged and esl.tuning is not full_scale and esl.row_kg < 0.5 * esl.model.full_scale_kg
    # a real retune: the lightest row's observer bandwidth and boom-rate gain are not the full-scale row's
    proposed = esl.esl.laws["proposed"]
    assert proposed.eso.bandwidth == esl.tuning.parameters.observer_bandwidth != full_scale.parameters.observer_bandwidth
    assert esl.boom_rate.observer.k1 == esl.tuning.limits["boom_rate_k1"] != full_scale.limits["boom_rate_k1"]
    assert expms == []
