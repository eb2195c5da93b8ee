"""sim.plant in the real scheduler (run_stepped) and the scenario library."""

from __future__ import annotations

import math

import numpy as np
import pytest

from felfw.config import load_config
from felfw.errors import ConfigError
from felfw.runtime import run_stepped
from sim.scenario import list_scenarios, load_scenario

DEG = math.pi / 180.0
REQUIRED = ["lift-slow", "lift-medium", "lift-fast", "lower-slow", "lower-medium", "lower-fast", "lower-pulsed",
            "lower-low-rpm", "rpm-step", "work-cycle", "slope"]


def _cfg(loader="RL-80", implement="bucket-200", **params):
    return load_config(loader, implement, overrides={"bus": {"enabled": False}, "plugins": {
        "plant": {"type": "sim.plant", "params": params},
        "manual": {"type": "core.manual"}}})


def test_library_has_every_required_scenario_and_one_per_sensor_fault():
    names = list_scenarios()
    assert set(REQUIRED) <= set(names)
    for sensor in ("theta1", "theta2", "p1a", "p1b", "p2a", "p2b", "ps", "ppb", "x1", "x2", "pitch", "roll", "rpm"):
        for kind in ("offset", "gain", "delay", "dropout", "stuck", "out-of-range"):
            assert f"fault-{sensor}-{kind}" in names
    for name in names:
        load_scenario(name)  # each one validates


def test_esl_is_engaged_before_the_boom_moves():
    for name in REQUIRED:
        sc = load_scenario(name)
        p = sc.profiles(1000.0)
        t = np.arange(0.0, sc.duration_s, 0.01)
        moving = np.array([abs(p.joy_boom.value(x)) > 0.0 for x in t])
        engaged = np.array([p.esl_enable.value(x) >= 0.5 for x in t])
        assert moving.any(), name
        assert engaged[np.argmax(moving)] and np.argmax(engaged) < np.argmax(moving), name


def test_bad_scenario_names_the_problem(tmp_path):
    with pytest.raises(ConfigError, match="unknown scenario 'lift-sloow'"):
        load_scenario("lift-sloow")
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration_s: 10\ndriver: {joy_boom: {pulses: {period_s: 1, width_s: 2, amplitude: 1}}}\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: driver.joy_boom.pulses: expected 0 < width_s <= period_s"):
        load_scenario(bad).profiles(1000.0)
    typo = tmp_path / "typo.yaml"
    typo.write_text("duration_s: 10\ndriverr: {}\n")
    with pytest.raises(ConfigError, match=r"typo.yaml: driverr: Extra inputs are not permitted"):
        load_scenario(typo)


def test_lift_in_the_loop_sensors_follow_the_truth():
    r = run_stepped(_cfg(scenario="lift-fast", payload="full"), 14.0,
                    record=["theta1", "theta1_true", "theta2", "theta2_true", "p1a", "p1a_true", "u1", "joy_boom",
                            "payload_kg", "esl_enable"])
    tr = r.trace
    assert r.report["realtime_factor"] > 0 and not r.faults
    assert tr["payload_kg"][0] == 1200.0
    # the manual controller passes the joystick on; the plant moves the boom up
    assert np.max(tr["u1"]) == 1.0 and tr["theta1_true"][-1] - tr["theta1_true"][0] > 30 * DEG
    # the sensors read the truth within their noise (0.03 deg, 0.5 bar) and resolution
    assert np.std(tr["theta1"] - tr["theta1_true"]) / DEG < 0.04
    assert np.std(tr["p1a"] - tr["p1a_true"]) / 1e5 < 0.6
    assert np.max(np.abs(tr["theta2"] - tr["theta2_true"])) / DEG < 0.2
    # the plant acts on u1 of the previous tick: the boom starts after the joystick does
    k_joy = int(np.argmax(tr["joy_boom"] > 0.3))
    k_move = int(np.argmax(tr["theta1_true"] > tr["theta1_true"][0] + 0.05 * DEG))
    assert k_move > k_joy


def test_fault_scenario_in_the_loop_stuck_sensor():
    r = run_stepped(_cfg(scenario="fault-theta1-stuck"), 12.0, record=["theta1", "theta1_true"])
    t = r.t
    after = t > 5.05
    assert np.ptp(r.trace["theta1"][after]) == 0.0  # frozen
    assert np.ptp(r.trace["theta1_true"][after]) > 5 * DEG  # while the boom goes on lifting


def test_loader_swap_is_a_config_change():
    r = run_stepped(_cfg("RL-60", "pallet-fork", scenario="lift-medium", payload="full"), 10.0, record=["theta1_true", "payload_kg"])
    assert r.trace["payload_kg"][0] == 900.0  # FS = min(900, 1000)
    assert r.trace["theta1_true"][-1] > r.trace["theta1_true"][0] + 10 * DEG


def test_effects_none_removes_hidden_sensor_errors():
    r = run_stepped(_cfg(scenario="fault-p1a-offset", effects="none"), 8.0, record=["p1a", "p1a_true"])
    # a fault is not a hidden effect: it stays; a static offset would have gone
    d = r.trace["p1a"] - r.trace["p1a_true"]
    assert abs(np.mean(d[r.t < 4.9])) < 0.3e5 and np.mean(d[r.t > 5.1]) == pytest.approx(10e5, abs=0.3e5)


def test_payload_param_changes_live():
    from felfw.scheduler import Scheduler

    sched = Scheduler(_cfg(scenario="lift-medium", payload="empty"))
    sched.start()
    plant = sched.slots["plant"].plugin
    try:
        plant.update(0.0, 0.01)
        plant.on_params(plant.Params.model_validate({**plant.params.model_dump(), "payload": "full"}))
        for k in range(1, 30):
            plant.update(k * 0.01, 0.01)
        assert sched.signals["payload_kg"].value == 1200.0
        # the loader sags onto the new load at once, then holds: p1a rises by the payload's torque
        assert sched.signals["p1a_true"].value > 60e5
    finally:
        sched.stop()
