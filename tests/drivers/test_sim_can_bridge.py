"""Sim-in-the-loop through the CAN driver path: the plant's sensors and valve ECU on a bus
(sim.can_bridge), the firmware's can.sensors / can.valves on the other side, against the same
scenario run on direct signals."""

from __future__ import annotations

import math
import uuid

import numpy as np
import pytest

from felfw.config import load_config
from felfw.registry import load_type, register_type
from felfw.runtime import run_stepped
from felfw.scheduler import Scheduler

DURATION_S = 6.0
SCENARIO = "lift-medium"


def ensure_types(*names: str) -> None:
    """Entry points of the simulator and ESL, registered by hand where this checkout's install
    predates them."""
    import importlib

    where = {"sim.plant": ("plugins.sim_plant", "SimPlant"), "esl.gamma": ("plugins.esl", "EslGamma"),
             "esl.controller": ("plugins.esl", "EslController")}
    for name in names:
        try:
            load_type(name)
        except Exception:
            module, cls = where[name]
            register_type(name, getattr(importlib.import_module(module), cls))


@pytest.fixture(scope="module", autouse=True)
def plant_type():
    ensure_types("sim.plant")


def plant_plugin(scenario=SCENARIO):
    return {"type": "sim.plant", "params": {"scenario": scenario, "seed": 3}}


MANUAL = {"manual": {"type": "core.manual"}}
ESL = {"manual": {"type": "core.manual", "params": {"sections": ["boom"]}},
       "gamma": {"type": "esl.gamma", "params": {"frame": "tractor"}},  # no IMU on the CAN bus
       "esl": {"type": "esl.controller"}}
FW_SIGNALS = ["theta1", "theta2", "p1a", "p1b", "p2a", "p2b", "ps", "ppb", "joy_boom", "joy_tool", "esl_enable",
              "x1", "x2", "rpm"]


def direct_run(control=MANUAL, scenario=SCENARIO, duration_s=DURATION_S, record=("theta1_true", "u1")):
    cfg = load_config("RL-80", "bucket-200", check_plugins=False, overrides={
        "bus": {"enabled": False}, "plugins": {"plant": plant_plugin(scenario), **control}})
    r = run_stepped(cfg, duration_s, record=list(record))
    return r.trace, r.report, r.faults


def can_run(interface: str, control=MANUAL, scenario=SCENARIO, duration_s=DURATION_S,
            record=("theta1_true", "u1"), valves=None, fw_record=("theta1",)):
    """Plant and firmware as two schedulers stepped in lockstep, joined only by the CAN bus."""
    channel = f"sil-{uuid.uuid4().hex[:8]}"
    bus = {"interface": interface, "channel": channel}
    if interface == "zenoh":
        bus["bus_options"] = {"machine": "silcan"}
    plant_cfg = load_config("RL-80", "bucket-200", check_plugins=False, overrides={
        "bus": {"enabled": False},
        "plugins": {"plant": plant_plugin(scenario), "bridge": {"type": "sim.can_bridge", "params": bus}}})
    fw_cfg = load_config("RL-80", "bucket-200", check_plugins=False, overrides={
        "bus": {"enabled": False},
        "plugins": {"sensors": {"type": "can.sensors", "params": {**bus, "signals": FW_SIGNALS}},
                    **control, "valves": {"type": "can.valves", "params": {**bus, **(valves or {})}}}})
    plant, fw = Scheduler(plant_cfg), Scheduler(fw_cfg)
    plant.start()
    fw.start()
    n = int(round(duration_s * plant.rate_hz))
    trace = {name: np.zeros(n) for name in record}
    trace.update({f"fw_{name}": np.zeros(n) for name in fw_record})
    try:
        for k in range(n):
            plant.step(k)
            fw.step(k)
            for name in record:
                trace[name][k] = plant.signals[name].value
            for name in fw_record:
                sig = fw.signals[name]
                trace[f"fw_{name}"][k] = sig.value if sig.valid else math.nan
        reports = {name: sched.slots[name].plugin.report() for sched, names in ((plant, ["bridge"]), (fw, list(fw.slots)))
                   for name in names}
        faults = fw.faults.raised() + plant.faults.raised()
    finally:
        fw.stop()
        plant.stop()
    return trace, reports, faults


@pytest.mark.parametrize("interface", ["virtual", "zenoh"])
def test_can_path_moves_the_loader_like_direct_signals(interface):
    direct, _, faults_direct = direct_run()
    trace, reports, faults = can_run(interface)
    th_direct, u1_direct = direct["theta1_true"], direct["u1"]
    th_can, u1_can, fw_theta1 = trace["theta1_true"], trace["u1"], trace["fw_theta1"]
    assert faults_direct == [] and faults == [], faults
    # the driver did lift: the boom rose by a real amount in both runs
    rise = th_direct[-1] - th_direct[0]
    assert rise > math.radians(5.0)
    # the CAN path adds a tick of delay each way and one for the sensor read: the boom lags by
    # at most 3 ticks at its top speed, plus the 0.01 deg angle resolution
    speed = float(np.max(np.abs(np.diff(th_direct)))) * 100.0  # rad/s
    bound = speed * 0.03 + math.radians(0.01)
    err = float(np.max(np.abs(th_can - th_direct)))
    assert err < bound, f"max boom difference {math.degrees(err):.3f} deg, bound {math.degrees(bound):.3f} deg"
    assert abs(th_can[-1] - th_direct[-1]) < bound
    # the firmware's view over CAN is the plant's sensor, within noise and resolution
    ok = np.isfinite(fw_theta1)
    assert ok[10:].all()  # never invalid once running
    assert np.std(fw_theta1[10:] - th_can[9:-1]) < math.radians(0.05)  # 0.03 deg sensor noise
    # every frame passed its checks; none lost
    assert reports["sensors"]["faults"] == {k: 0 for k in reports["sensors"]["faults"]}
    assert reports["sensors"]["lost"] == 0 and reports["bridge"]["valve_frames"]["lost"] == 0
    assert reports["valves"]["frames_sent"] >= int(DURATION_S * 100)
    assert max(np.max(u1_can), np.max(u1_direct)) > 0.5  # the valve did get the lift command


@pytest.mark.parametrize("scenario", ["lift-medium", "lower-medium"])
def test_esl_over_the_zenoh_can_channel_gives_the_direct_signal_results(scenario):
    """Acceptance (issue 7): sim-in-the-loop over the Zenoh-carried CAN channel gives the same ESL
    results as over direct signals, within noise. The error is scored against the plant's truth in
    both runs (gamma_true - gamma_ref): the ESL plugin's own report uses gamma_true only where it
    shares a process with the plant, i.e. in the direct run, so its figures are not comparable."""
    ensure_types("esl.gamma", "esl.controller")
    direct, _, faults_direct = direct_run(ESL, scenario, 12.0, ("gamma_true", "gamma_ref", "theta1_true"))
    trace, reports, faults = can_run("zenoh", ESL, scenario, 12.0, ("gamma_true", "theta1_true"),
                                     fw_record=("theta1", "gamma_ref"))
    assert faults_direct == [] and faults == [], faults
    moved = abs(direct["theta1_true"][-1] - direct["theta1_true"][0])
    assert moved > math.radians(5.0)  # the boom really moved: self-levelling had work to do
    settled = slice(200, None)  # from 2 s: ESL engaged and settled in both runs
    err_direct = np.degrees(direct["gamma_true"] - direct["gamma_ref"])[settled]
    err_can = np.degrees(trace["gamma_true"] - trace["fw_gamma_ref"])[settled]
    assert np.isfinite(err_can).all() and np.isfinite(err_direct).all()  # ESL never dropped out
    max_direct, max_can = np.max(np.abs(err_direct)), np.max(np.abs(err_can))
    rms_direct, rms_can = np.sqrt(np.mean(err_direct**2)), np.sqrt(np.mean(err_can**2))
    assert max_can < 2.0 and max_direct < 2.0  # the ESL requirement (loaders.json) both ways
    # within noise: the sensors' 0.03 deg noise and 0.01 deg resolution
    assert abs(max_can - max_direct) < 0.05, f"max error {max_can:.3f} deg over CAN, {max_direct:.3f} deg direct"
    assert abs(rms_can - rms_direct) < 0.01, f"rms error {rms_can:.4f} deg over CAN, {rms_direct:.4f} deg direct"
    dev = np.degrees(np.max(np.abs(trace["gamma_true"][settled] - direct["gamma_true"][settled])))
    assert dev < 0.3, f"the implement angle differs by up to {dev:.3f} deg"
    assert reports["sensors"]["lost"] == 0 and sum(reports["sensors"]["faults"].values()) == 0
