"""Non-finite inputs never command the tilt: a NaN or infinite tilt joystick is neutral, and a law
demand that is not finite (a NaN gamma reaching the laws, an infinite damping rate) faults ESL to
neutral until the driver re-engages it (felfw.control.self_levelling, module text). A conditional
clamp sent each of them to a bound: full tilt out (-1) for a NaN."""

import math
import uuid

import numpy as np
import pytest

from felfw.control.self_levelling import SelfLevelling
from felfw.control.tilt_controllers import ProposedController, ProposedGains
from felfw.control.valve import TiltValveMap

from .plant312 import ARM_M_PER_RAD, DEAD_ZONE, Plant312, boom_profile, run_loop, single

DT = 0.01
TAU = 0.04  # s, the spool time constant
LOWER_FAST = -0.15  # rad/s of boom rate (8.6 deg/s)
NAN, INF = math.nan, math.inf
deg = math.degrees


def proposed() -> SelfLevelling:
    return single(ProposedController(DT, ProposedGains(), TAU))


def test_a_non_finite_joystick_with_esl_off_is_neutral():
    esl = proposed()
    for joy in (NAN, INF, -INF):
        assert esl.step(0.0, 1.5, 0.0, 0.0, False, joy) == 0.0 and not esl.overriding
    # a lever beyond its range is still the full lever in its direction, within it the lever itself
    assert [esl.step(0.0, 1.5, 0.0, 0.0, False, j) for j in (1.3, -2.0, -0.4, 1.0)] == [1.0, -1.0, -0.4, 1.0]


@pytest.mark.parametrize("joy", [NAN, INF, -INF])
def test_a_non_finite_joystick_with_esl_on_is_a_centred_lever(joy):
    # lowering fast with the joystick not finite throughout: never an override, the same u2 tick
    # for tick as with the lever centred, and the tool held level
    def lower(lever):
        esl = proposed()
        res = run_loop(esl, Plant312(), lambda t: boom_profile(t, LOWER_FAST), joy=lambda t: lever)
        return esl, res

    esl, res = lower(joy)
    _, centred = lower(0.0)
    assert not esl.overriding and esl.engaged and not esl.faulted
    assert np.array_equal(res.u2, centred.u2)
    assert np.abs(res.u2).max() < 0.9  # never the full command a clamped NaN was (-1)
    assert deg(np.abs(res.window(4, 9)).max()) < 0.1
    assert esl.gamma_ref == 0.0  # the reference of the engage: no override moved it


def lowering_with_a_bad_tick(bad_tick: int, bad: dict, off_tick: int, duration_s: float = 10.0):
    """ESL engaged on a fast lowering (plant of eq. 3.12); at bad_tick one step gets the inputs of
    `bad` (gamma, joy_tool, damping_rate); the driver switches ESL off for the one tick off_tick."""
    esl = proposed()
    plant = Plant312()
    n = int(round(duration_s / DT))
    u, faulted, err = np.zeros(n), np.zeros(n, bool), np.full(n, np.nan)
    theta1, u2 = math.radians(90.0), 0.0
    for k in range(n):
        t = k * DT
        w = boom_profile(t, LOWER_FAST)
        plant.advance(u2, w, DT)
        theta1 += w * DT
        args = {"gamma": plant.gamma, "joy_tool": 0.0, "damping_rate": 0.0} | (bad if k == bad_tick else {})
        u2 = esl.step(args["gamma"], theta1, math.pi / 2 - theta1 + plant.gamma, w, k != off_tick, args["joy_tool"],
                      False, args["damping_rate"])
        u[k], faulted[k] = u2, esl.faulted
        if esl.engaged:
            err[k] = plant.gamma - esl.gamma_ref
    return esl, u, faulted, err


@pytest.mark.parametrize("bad", [{"gamma": NAN}, {"gamma": INF}, {"damping_rate": NAN}, {"damping_rate": INF},
                                 {"damping_rate": -INF}, {"gamma": NAN, "joy_tool": 0.6}],
                         ids=["gamma-nan", "gamma-inf", "damping-nan", "damping-inf", "damping-minus-inf",
                              "gamma-nan-overriding"])
def test_a_non_finite_demand_faults_to_neutral_until_re_engaged(bad):
    # one bad tick at 3 s while the boom lowers at 8.6 deg/s; ESL off for one tick at 5 s, on again
    bad_tick, off_tick = 300, 500
    esl, u, faulted, err = lowering_with_a_bad_tick(bad_tick, bad, off_tick)
    assert u[bad_tick] == 0.0 and faulted[bad_tick]  # neutral, not the full command of a clamped NaN
    # neutral on every finite tick after it, ESL still switched on: it stays off until re-engaged
    assert np.all(u[bad_tick:off_tick + 1] == 0.0) and faulted[bad_tick:off_tick].all()
    assert not np.isfinite(err[bad_tick:off_tick + 1]).any()  # not engaged
    # with the tilt shut the lowering boom tilts the tool: ~0.3 rad in 2 s, none of it levelled
    assert not faulted[off_tick + 1:].any() and esl.engaged
    assert np.isfinite(err[off_tick + 1:]).all()
    # re-engaged at the angle of that moment, ESL levels again while the boom still lowers (to 9 s):
    # the laws start from rest into the full boom rate (0.72 deg peak; the ramped onset at 1 s gave
    # 0.47), back within 0.5 deg 0.5 s on and 0.05 deg after that (0.01)
    t = np.arange(len(u)) * DT
    assert deg(np.abs(err[t > 5.0]).max()) < 1.0
    assert deg(np.abs(err[(t >= 5.5) & (t <= 9.0)]).max()) < 0.05
    assert np.abs(u[(t > 5.0) & (t < 9.0)]).max() > 0.1  # the law drives the tilt again


def test_a_nan_rate_gain_faults_to_neutral():
    # the valve's rate gains NaN (its lever at a NaN tool angle): the clamp to them takes no branch
    valve = TiltValveMap(lambda theta2: ARM_M_PER_RAD + 0.0 * theta2, 0.25 * ARM_M_PER_RAD, 0.60 * ARM_M_PER_RAD,
                         DEAD_ZONE)
    esl = single(ProposedController(DT, ProposedGains(), TAU), valve)
    esl.step(0.0, 1.5, 0.0, 0.0, True, 0.0)
    assert esl.step(0.0, 1.5, NAN, 0.0, True, 0.0) == 0.0 and esl.faulted and esl.nonfinite_demand
    assert esl.step(0.0, 1.5, 0.0, 0.0, True, 0.0) == 0.0  # the next finite tick: still neutral
    # the map itself: a NaN or infinite opening is no current (a clamped NaN was -1, full tilt out)
    assert valve.current(NAN) == valve.current(INF) == valve.current(-INF) == 0.0
    assert valve.command_at(NAN, 0.25, 0.6) == 0.0
    assert valve.current(1.0) == 1.0 and valve.current(-1.0) == -1.0 and DEAD_ZONE[0] < valve.current(0.0) < DEAD_ZONE[1]


# -- the plugin in the scheduler, with the simulated loader and the CAN valve driver ----------------

NAN_TICK = 250  # 2.5 s: ESL engaged at 0.5 s, the boom lowering from 1.5 s


def nan_gamma_type():
    from plugins.esl import EslGamma

    class NanGamma(EslGamma):
        """esl.gamma with one NaN sample (a fault upstream of ESL)."""

        def update(self, t, dt):
            super().update(t, dt)
            if int(round(t * self.ctx.rate_hz)) == NAN_TICK:
                self.gamma.set(math.nan, t)

    return NanGamma


def test_the_plugin_raises_esl_demand_and_the_valves_send_neutral(tmp_path):
    import can
    import yaml

    from felfw.cli.esl import controller_plugins
    from felfw.drivers.can_codec import CanDatabase, CanReceiver
    from felfw.registry import register_type
    from felfw.scheduler import Scheduler
    from sim.runs import sim_config

    register_type("test.nan_gamma", nan_gamma_type())
    channel = f"nan-{uuid.uuid4().hex[:8]}"
    plugins = controller_plugins("proposed")
    plugins["gamma"]["type"] = "test.nan_gamma"
    plugins["valves"] = {"type": "can.valves", "params": {"interface": "virtual", "channel": channel}}
    # lower-medium with ESL switched off at 3.5 s and on at 3.6 s
    spec = yaml.safe_load(open("sim/scenarios/lower-medium.yaml"))
    spec["driver"]["esl_enable"] = {"steps": [[0, 0], [0.5, 1], [3.5, 0], [3.6, 1]]}
    scenario = tmp_path / "lower-medium-off-on.yaml"
    scenario.write_text(yaml.safe_dump(spec))
    cfg = sim_config("RL-80", "bucket-200", str(scenario), controllers=plugins)
    ecu = can.Bus(interface="virtual", channel=channel)  # the valve ECU's side: what the driver sent
    db = CanDatabase()
    rx = CanReceiver(db, node="Valves")
    frame_id = db.frame("ValveCommand").frame_id
    sched = Scheduler(cfg)
    sched.start()
    try:
        sent, active, u2 = [], [], []
        for k in range(500):
            sched.step(k)
            while (msg := ecu.recv(0.0)) is not None:
                if msg.arbitration_id == frame_id:
                    assert rx.decode(msg.arbitration_id, msg.data, k * DT) == []
                    sent.append((rx.signals["u1"].value, rx.signals["u2"].value))
            active.append(sched.faults.is_active("esl", "esl.demand"))
            u2.append(sched.signals["u2"].value)
            assert len(sent) == k + 2  # activate's neutral, then one frame a tick
        records = [f for f in sched.faults.records if f.code == "esl.demand"]
    finally:
        sched.stop()
        ecu.shutdown()
    sent, active, u2 = np.array(sent[1:]), np.array(active), np.array(u2)
    k_off = 350
    # raised on the NaN's tick, once, naming it; active until the driver switches ESL off
    assert active[NAN_TICK:k_off].all() and not active[:NAN_TICK].any() and not active[k_off:].any()
    assert [r.active for r in records] == [True, False] and records[0].tick == NAN_TICK
    assert "gamma = nan" in records[0].message and "re-engaged" in records[0].message
    assert np.all(u2[NAN_TICK:k_off] == 0.0)  # ESL's own u2: neutral, never the full -1
    # the valve driver: neutral on both sections from that tick (an error fault), commands before
    # it (ESL levelling, the driver lowering) and again after the re-engage
    assert np.all(sent[NAN_TICK:k_off] == 0.0)
    assert np.abs(sent[200:NAN_TICK, 0]).min() > 0.3 and np.abs(sent[200:NAN_TICK, 1]).max() > 0.05
    assert np.abs(sent[400:, 0]).min() > 0.3 and np.abs(sent[400:, 1]).max() > 0.05
    esl = sched.slots["esl"].plugin.esl
    assert esl.engaged and not esl.faulted


def test_a_non_finite_demand_during_the_standstill_hold_faults_that_tick():
    # the hold sends 0 whatever the laws say, but they still step: a NaN there (a NaN boom rate
    # through the feed-forward, here the law itself) would stay in their state and fault ESL only
    # when the boom next moves, naming the wrong cause
    from felfw.control.self_levelling import ModeSchedule

    from .plant312 import nominal_valve

    law = ProposedController(DT, ProposedGains(), TAU)
    esl = SelfLevelling({law.name: law}, ModeSchedule(law.name, law.name, law.name), nominal_valve(), DT,
                        hold_band=(math.radians(0.05), math.radians(0.1)))
    for _ in range(100):  # 1 s of a still boom, the tool level: the hold closes the valve
        u2 = esl.step(0.0, 1.2, 0.37, 0.0, True, 0.0)
    assert esl.holding and u2 == 0.0 and esl.engaged
    step = law.step
    law.step = lambda *args: NAN  # one tick's demand not finite
    u2 = esl.step(0.0, 1.2, 0.37, 0.0, True, 0.0)
    law.step = step
    assert u2 == 0.0 and esl.faulted and esl.nonfinite_demand and not esl.engaged
    assert esl.step(0.0, 1.2, 0.37, 0.0, True, 0.0) == 0.0 and esl.faulted  # off until re-engaged
