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


@pytest.fixture(scope="module", autouse=True)
def sim_plant_type():
    try:
        load_type("sim.plant")
    except Exception:  # the simulator's entry point is not installed yet in this checkout
        from plugins.sim_plant import SimPlant

        register_type("sim.plant", SimPlant)


def plant_plugin():
    return {"type": "sim.plant", "params": {"scenario": SCENARIO, "seed": 3}}


def direct_run():
    cfg = load_config("RL-80", "bucket-200", check_plugins=False, overrides={
        "bus": {"enabled": False}, "plugins": {"plant": plant_plugin(), "manual": {"type": "core.manual"}}})
    r = run_stepped(cfg, DURATION_S, record=["theta1_true", "theta2_true", "u1"])
    return r.trace["theta1_true"], r.trace["u1"], r.faults


def can_run(interface: str):
    channel = f"sil-{uuid.uuid4().hex[:8]}"
    bus = {"interface": interface, "channel": channel}
    if interface == "zenoh":
        bus["bus_options"] = {"machine": "silcan"}
    plant_cfg = load_config("RL-80", "bucket-200", check_plugins=False, overrides={
        "bus": {"enabled": False},
        "plugins": {"plant": plant_plugin(), "bridge": {"type": "sim.can_bridge", "params": bus}}})
    fw_cfg = load_config("RL-80", "bucket-200", overrides={
        "bus": {"enabled": False},
        "plugins": {"sensors": {"type": "can.sensors", "params": {**bus, "signals": [
                        "theta1", "theta2", "p1a", "p1b", "p2a", "p2b", "ps", "ppb", "joy_boom", "joy_tool",
                        "esl_enable", "x1", "x2", "rpm"]}},
                    "manual": {"type": "core.manual"},
                    "valves": {"type": "can.valves", "params": bus}}})
    plant, fw = Scheduler(plant_cfg), Scheduler(fw_cfg)
    plant.start()
    fw.start()
    n = int(round(DURATION_S * plant.rate_hz))
    theta1_true, u1_plant, fw_theta1 = np.zeros(n), np.zeros(n), np.zeros(n)
    try:
        for k in range(n):
            plant.step(k)
            fw.step(k)
            theta1_true[k] = plant.signals["theta1_true"].value
            u1_plant[k] = plant.signals["u1"].value
            fw_theta1[k] = fw.signals["theta1"].value if fw.signals["theta1"].valid else math.nan
        reports = {name: slot.plugin.report() for name, slot in
                   [("bridge", plant.slots["bridge"]), ("sensors", fw.slots["sensors"]), ("valves", fw.slots["valves"])]}
        faults = fw.faults.raised() + plant.faults.raised()
    finally:
        fw.stop()
        plant.stop()
    return theta1_true, u1_plant, fw_theta1, reports, faults


@pytest.mark.parametrize("interface", ["virtual", "zenoh"])
def test_can_path_moves_the_loader_like_direct_signals(interface):
    th_direct, u1_direct, faults_direct = direct_run()
    th_can, u1_can, fw_theta1, reports, faults = can_run(interface)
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
