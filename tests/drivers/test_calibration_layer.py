"""The calibration section's pressure gains and offsets and the channels' alignment delays
(felfw.drivers.calibration): the schema refuses a value in the wrong unit in one line, can.sensors
and the simulator's drivers apply them (corrected = gain x raw + offset, then the delay), and the
identity defaults change no reading."""

from __future__ import annotations

import math
import uuid

import pytest
import yaml

from felfw.config import load_config
from felfw.drivers.calibration import DelayLine, corrections, delays
from felfw.errors import ConfigError
from felfw.scheduler import Scheduler

from .test_can_plugins import DEG, SENSORS, Machine

BAR = 1e5


def _layer(tmp_path, calibration: dict):
    path = tmp_path / "tractor-9.yaml"
    path.write_text(yaml.safe_dump({"calibration": calibration}))
    return path


@pytest.mark.parametrize("key, value, says", [
    ("p1a_offset_bar", 40, "calibration.p1a_offset_bar = 40: expected bar (-20..20)"),  # 40 bar: a broken transducer
    ("p1b_offset_bar", 5e5, "calibration.p1b_offset_bar = 500000.0: expected bar (-20..20)"),  # Pa where bar is expected
    ("ps_offset_bar", 10, "calibration.ps_offset_bar = 10: expected bar (-7.5..7.5)"),  # the supply's 1.5 bar accuracy
    ("p1a_gain", 3, "calibration.p1a_gain = 3: expected a normalised value (0.95..1.05)"),  # a percentage
    ("theta1_delay_s", 50, "calibration.theta1_delay_s = 50: expected seconds (0..0.1)"),  # ms where s is expected
    ("p2a_delay_s", -0.01, "calibration.p2a_delay_s = -0.01: expected seconds (0..0.1)"),  # a channel cannot be advanced
])
def test_a_value_in_the_wrong_unit_is_one_line_naming_file_key_and_unit(tmp_path, key, value, says):
    layer = _layer(tmp_path, {key: value})
    with pytest.raises(ConfigError) as err:
        load_config("RL-80", "bucket-200", files=[layer])
    msg = str(err.value)
    assert msg.startswith(f"{layer}: {says}"), msg
    assert "\n" not in msg


def test_an_offset_key_in_the_wrong_unit_is_refused(tmp_path):
    layer = _layer(tmp_path, {"p1a_offset_Pa": 3e5})
    with pytest.raises(ConfigError, match=r"calibration\.p1a_offset_Pa"):
        load_config("RL-80", "bucket-200", files=[layer])


def test_corrections_are_si_and_the_defaults_are_the_identity():
    cfg = load_config("RL-80", "bucket-200")
    assert set(corrections(cfg.calibration).values()) == {(1.0, 0.0)} and delays(cfg.calibration) == {}
    cal = {"p1a_gain": 0.97, "p1a_offset_bar": -5.0, "theta1_offset_deg": 1.0, "theta1_delay_s": 0.05}
    c = corrections(cal)
    assert c["p1a"] == (0.97, -5.0 * BAR) and c["theta1"] == (1.0, math.radians(1.0)) and c["p1b"] == (1.0, 0.0)
    assert delays(cal) == {"theta1": 0.05}


def test_a_delay_line_releases_each_sample_its_delay_later_and_forgets_on_a_fault():
    line = DelayLine(0.03)
    out = []
    for k in range(8):
        t = k / 100
        line.push(t, float(k))
        out.append(line.release(t))
    assert out[:3] == [None, None, None]  # the first sample is due 3 ticks on
    assert [v for _, v in out[3:]] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert out[3][0] == pytest.approx(0.03)  # it stands for the instant it is released at
    line.clear()
    assert line.release(1.0) is None  # nothing from before the fault comes out later


@pytest.fixture
def calibrated_rig():
    channel = f"t-{uuid.uuid4().hex[:8]}"
    machine = Machine(channel)
    bus = {"interface": "virtual", "channel": channel}
    cfg = load_config("RL-80", "bucket-200", overrides={
        "bus": {"enabled": False},
        "calibration": {"p1a_gain": 0.97, "p1a_offset_bar": -5.0, "ps_gain": 1.01, "ps_offset_bar": 1.0,
                        "theta1_gain": 1.01, "theta1_offset_deg": 0.5, "theta1_delay_s": 0.03},
        "plugins": {"sensors": {"type": "can.sensors", "params": {**bus, "signals": SENSORS}}, "manual": {"type": "core.manual"},
                    "valves": {"type": "can.valves", "params": bus}}})
    sched = Scheduler(cfg)
    sched.start()
    yield machine, sched
    sched.stop()
    machine.close()


def test_can_sensors_apply_the_pressure_corrections_and_hold_a_delayed_channel_back(calibrated_rig):
    machine, sched = calibrated_rig
    s = sched.signals
    stamps = []
    for k in range(12):
        if k == 6:
            machine.theta1_deg = 90.0  # a step of the boom angle at tick 6
        machine.tick(k)
        sched.step(k)
        machine.drain_commands()
        stamps.append((s["theta1"].valid, s["theta1"].value if s["theta1"].valid else None))
    # the transducers' frames carry 80 bar (p1a) and 95 bar (ps): gain x raw + offset, in Pa
    assert s["p1a"].value == pytest.approx(0.97 * 80e5 - 5.0 * BAR, abs=2e3)
    assert s["ps"].value == pytest.approx(1.01 * 95e5 + 1.0 * BAR, abs=2e3)
    assert s["p1b"].value == pytest.approx(5e5, abs=2e3)  # no key: as read
    # theta1 is held back 3 ticks (30 ms at 100 Hz): the step shows at tick 9, corrected
    values = [v for _, v in stamps]
    assert values[:3] == [None, None, None] and all(v is not None for v in values[3:])
    before, after = 1.01 * 80.0 * DEG + math.radians(0.5), 1.01 * 90.0 * DEG + math.radians(0.5)
    assert all(abs(v - before) < 0.006 * DEG for v in values[3:9]), values
    assert all(abs(v - after) < 0.006 * DEG for v in values[9:]), values
    assert s["theta1"].stamp == pytest.approx(11 / 100)


def test_a_delayed_channel_goes_invalid_at_once_when_its_frames_stop(calibrated_rig):
    machine, sched = calibrated_rig
    for k in range(10):
        machine.tick(k)
        sched.step(k)
    assert sched.signals["theta1"].valid
    machine.silent.add("BoomToolAngles")
    k = 10
    while sched.signals["p1a"].valid and k < 100:  # another frame's signal: still sent
        machine.tick(k)
        sched.step(k)
        if not sched.signals["theta1"].valid:
            break
        k += 1
    timed_out_at = k
    assert not sched.signals["theta1"].valid and sched.signals["p1a"].valid
    for j in range(k + 1, k + 6):  # nothing held back comes out after the fault
        machine.tick(j)
        sched.step(j)
        assert not sched.signals["theta1"].valid
    assert timed_out_at < 100


def _readings(calibration, scenario="lift-medium", ticks=150, machine=None):
    from sim.session import SimSession

    s = SimSession(load_config("RL-80", "bucket-200"), scenario, seed=3, calibration=calibration, machine=machine)
    s.start()
    out = [list(s.reading_values)]
    for k in range(1, ticks):
        s.tick(k, s.joystick.get("joy_boom", 0.0) or 0.0, 0.0)
        out.append(list(s.reading_values))
    return s.sensor_set.names, out


def test_identity_calibration_changes_no_simulated_reading():
    """The nominal machine's drivers with the identity (the schema's defaults, written out or
    empty) read bit for bit what they read with no calibration."""
    cfg = load_config("RL-80", "bucket-200")
    names, none = _readings(None)
    assert _readings({})[1] == none
    assert _readings(cfg.calibration.model_dump())[1] == none


def test_simulated_drivers_apply_the_pressure_corrections_and_the_delays():
    names, raw = _readings(None)
    cal = {"p1a_gain": 0.97, "p1a_offset_bar": -5.0, "p2b_delay_s": 0.05}
    _, fixed = _readings(cal)
    i, j = names.index("p1a"), names.index("p2b")
    for r, f in zip(raw, fixed):
        if r[i] is not None:
            assert f[i] == 0.97 * r[i] - 5.0 * BAR
    got = [f[j] for f in fixed]
    want = [None] * 5 + [r[j] for r in raw[:-5]]  # 50 ms is 5 ticks at 100 Hz
    assert got == want
