"""The DBC codec: SI round trip, and every kind of bad frame gives its fault and never a fresh value."""

from __future__ import annotations

import math

import pytest

from felfw.drivers.can_codec import (
    FAULT_CHECKSUM,
    FAULT_COUNTER,
    FAULT_LENGTH,
    FAULT_RANGE,
    FAULT_TIMEOUT,
    FAULT_UNKNOWN_ID,
    CanDatabase,
    CanReceiver,
    CanTransmitter,
    crc8_j1850,
)
from felfw.errors import ConfigError

DEG = math.pi / 180


@pytest.fixture(scope="module")
def db():
    return CanDatabase()


def angles(tx, theta1_deg=95.0, theta2_deg=-12.5):
    return tx.encode("BoomToolAngles", {"theta1": theta1_deg * DEG, "theta2": theta2_deg * DEG})


def test_crc8_j1850_check_value():
    assert crc8_j1850(b"123456789") == 0x4B


def test_dbc_covers_every_sensor_and_valve_signal(db):
    names = set(db.signal_names(list(db.by_id.values())))
    assert names == {"theta1", "theta2", "p1a", "p1b", "p2a", "p2b", "ps", "ppb", "x1", "x2",
                     "joy_boom", "joy_tool", "esl_enable", "rpm", "u1", "u2"}
    assert all(f.protected for f in db.by_id.values() if f.name != "EngineSpeed")
    assert db.frame("BoomToolAngles").signals[0].timeout_s == pytest.approx(0.030)


def test_roundtrip_in_si_within_resolution(db):
    tx, rx = CanTransmitter(db), CanReceiver(db)
    frames = [angles(tx, 95.0, -12.5),
              tx.encode("LiftPressures", {"p1a": 123.45e5, "p1b": 7.5e5}),
              tx.encode("CylinderExtensions", {"x1": 0.4321, "x2": 0.25}),
              tx.encode("JoystickState", {"joy_boom": -0.5, "joy_tool": 0.25, "esl_enable": 1}),
              tx.encode("EngineSpeed", {"rpm": 1499.75})]
    for fid, data in frames:
        assert rx.decode(fid, data, t=1.0) == []
    v = {k: s.value for k, s in rx.signals.items() if s.fresh}
    assert abs(v["theta1"] - 95.0 * DEG) < 0.005 * DEG  # 0.01 deg resolution
    assert abs(v["theta2"] + 12.5 * DEG) < 0.005 * DEG
    assert abs(v["p1a"] - 123.45e5) < 0.005e5  # 0.01 bar
    assert abs(v["x1"] - 0.4321) < 0.5e-4  # 0.1 mm
    assert v["joy_boom"] == pytest.approx(-0.5) and v["esl_enable"] == 1.0
    assert v["rpm"] == pytest.approx(1499.75)
    assert rx.counts.frames == 5 and sum(rx.counts.faults.values()) == 0


def test_wrong_length_is_a_length_fault(db):
    tx, rx = CanTransmitter(db), CanReceiver(db)
    fid, data = angles(tx)
    [f] = rx.decode(fid, data[:6], t=0.0)
    assert f.code == FAULT_LENGTH and "BoomToolAngles" in f.message
    assert not rx.signals["theta1"].fresh


def test_unknown_id_is_reported_and_known_foreign_frames_are_not(db):
    rx = CanReceiver(db)
    [f] = rx.decode(0x7FF, bytes(8), t=0.0)
    assert f.code == FAULT_UNKNOWN_ID and "0x7FF" in f.message
    [f] = rx.decode(0x100, bytes(8), t=0.0, is_extended=True)  # same number, other id space
    assert f.code == FAULT_UNKNOWN_ID
    # the valve command is in the DBC but addressed to the valves: not ours, not a fault
    fid, data = CanTransmitter(db).encode("ValveCommand", {"u1": 0.3, "u2": 0.0})
    assert rx.decode(fid, data, t=0.0) == [] and rx.counts.ignored == 1


def test_failed_checksum_on_one_flipped_bit_or_a_misrouted_frame(db):
    tx, rx = CanTransmitter(db), CanReceiver(db)
    fid, data = angles(tx)
    for bit in range(56):  # every single-bit error in the payload and counter is caught
        bad = bytearray(data)
        bad[bit // 8] ^= 1 << (bit % 8)
        [f] = rx.decode(fid, bytes(bad), t=0.0)
        assert f.code == FAULT_CHECKSUM
    # a tilt-pressure frame put on the lift-pressure id: the id is in the checksum
    fid2, data2 = tx.encode("TiltPressures", {"p2a": 50e5, "p2b": 60e5})
    [f] = rx.decode(0x110, data2, t=0.0)
    assert f.code == FAULT_CHECKSUM
    assert not rx.signals["theta1"].fresh and not rx.signals["p1a"].fresh
    assert rx.counts.faults[FAULT_CHECKSUM] == 57


def test_frozen_counter_is_a_counter_fault_and_the_repeat_is_not_used(db):
    tx, rx = CanTransmitter(db), CanReceiver(db)
    fid, first = angles(tx, 90.0)
    assert rx.decode(fid, first, t=0.00) == []
    [f] = rx.decode(fid, first, t=0.01)  # the sender hung and repeats its last frame
    assert f.code == FAULT_COUNTER and "frozen" in f.message
    assert rx.signals["theta1"].stamp == 0.00  # the repeat did not refresh the value
    # lost frames are counted, and data after a gap is fresh again
    angles(tx), angles(tx)  # two frames lost on the bus
    fid, data = angles(tx, 91.0)
    assert rx.decode(fid, data, t=0.04) == []
    assert rx.counts.lost == 2 and rx.signals["theta1"].stamp == 0.04


def test_out_of_range_value_is_a_range_fault_and_invalidates_only_that_signal(db):
    tx, rx = CanTransmitter(db), CanReceiver(db)
    assert rx.decode(*angles(tx, 100.0, 10.0), t=0.0) == []
    # a broken boom sensor reads 200 deg: encodable (int16 x 0.01 deg) but outside the DBC range
    fid, data = _raw_angles(db, tx, 200.0, 11.0)
    [f] = rx.decode(fid, data, t=0.01)
    assert f.code == FAULT_RANGE and "theta1" in f.message
    assert not rx.signals["theta1"].fresh
    assert rx.signals["theta2"].fresh and abs(rx.signals["theta2"].value - 11 * DEG) < 1e-4


def _raw_angles(db, tx, theta1_deg, theta2_deg):
    """A frame whose raw field holds a value outside the DBC range (the encoder refuses to make one)."""
    from felfw.drivers.can_codec import frame_checksum

    spec = db.frame("BoomToolAngles")
    fid, data = angles(tx, 100.0, theta2_deg)
    data = bytearray(data)
    raw = int(round(theta1_deg / 0.01))
    data[0:2] = raw.to_bytes(2, "little", signed=True)
    data[spec.checksum_byte] = frame_checksum(fid, data, spec.checksum_byte)
    return fid, bytes(data)


def test_encoder_refuses_out_of_range_and_nan(db):
    tx = CanTransmitter(db)
    with pytest.raises(ValueError, match="theta1"):
        tx.encode("BoomToolAngles", {"theta1": 200 * DEG, "theta2": 0.0})
    with pytest.raises(ValueError, match="u1"):
        tx.encode("ValveCommand", {"u1": math.nan, "u2": 0.0})
    fid, data = tx.encode("ValveCommand", {"u1": 1.7, "u2": -3.0}, clamp=True)
    rx = CanReceiver(db, node="Valves")
    assert rx.decode(fid, data, t=0.0) == []
    assert rx.signals["u1"].value == pytest.approx(1.0) and rx.signals["u2"].value == pytest.approx(-1.0)


def test_per_signal_timeouts_from_the_dbc(db):
    tx, rx = CanTransmitter(db), CanReceiver(db, start_s=0.0)
    for k in range(5):
        t = 0.01 * k
        rx.decode(*angles(tx), t=t)
        rx.decode(*tx.encode("JoystickState", {"joy_boom": 0.1, "joy_tool": 0.0, "esl_enable": 1}), t=t)
        rx.decode(*tx.encode("EngineSpeed", {"rpm": 1200}), t=t)
        assert not [f for f in rx.expire(t) if "theta1" in f.message or "joy_boom" in f.message]
    # every sender stops at t = 0.04 s
    assert not [f for f in rx.expire(0.07) if "theta1" in f.message]  # 30 ms after: still fresh
    assert rx.signals["theta1"].fresh
    faults = rx.expire(0.0701 + 1e-3)
    assert {f.code for f in faults} == {FAULT_TIMEOUT}
    assert "theta1" in {f.message.split(":")[0] for f in faults}
    assert not rx.signals["theta1"].fresh and rx.signals["joy_boom"].fresh  # joystick: 60 ms
    assert rx.expire(0.0711) == []  # a timeout is reported once, not every tick
    rx.expire(0.11)
    assert not rx.signals["joy_boom"].fresh and rx.signals["rpm"].fresh  # rpm: 500 ms
    # p1a was never received: it times out from the start
    assert "p1a" in rx.timed_out()
    # a new good frame makes it fresh again
    rx.decode(*angles(tx), t=0.2)
    assert rx.signals["theta1"].fresh and "theta1" not in rx.timed_out()


def test_bad_dbc_is_a_one_line_config_error(tmp_path):
    bad = tmp_path / "bad.dbc"
    bad.write_text("VERSION \"x\"\nBO_ 100 Foo: 8 X\n SG_ a : 0|16@1+ (1,0) [0|1] \"furlong\" Y\n")
    with pytest.raises(ConfigError, match="furlong|not a valid DBC"):
        CanDatabase(bad)
    with pytest.raises(ConfigError, match="not found"):
        CanDatabase(tmp_path / "none.dbc")


from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=400, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.sampled_from([0x0A0, 0x100, 0x110, 0x111, 0x112, 0x120, 0x130, 0x140, 0x7FF, 0x000]),
                          st.binary(min_size=0, max_size=8), st.booleans()), max_size=30))
def test_fuzz_random_frames_never_raise_and_only_checked_frames_refresh(db, frames):
    """Random ids, lengths and bytes: the receiver never raises, and a protected signal only becomes
    fresh from a frame whose checksum is right for its id."""
    from felfw.drivers.can_codec import frame_checksum

    rx = CanReceiver(db)
    for k, (fid, data, ext) in enumerate(frames):
        before = {n: s.stamp for n, s in rx.signals.items()}
        faults = rx.decode(fid, data, t=float(k), is_extended=ext)
        assert all(f.code.startswith("can.") for f in faults)
        refreshed = [n for n, s in rx.signals.items() if s.stamp == float(k) and before[n] != float(k)]
        if refreshed:
            spec = db.by_id[fid]
            assert not ext and len(data) == spec.length
            if spec.checksum_byte is not None:
                assert data[spec.checksum_byte] == frame_checksum(fid, data, spec.checksum_byte)
    rx.expire(float(len(frames)) + 1.0)
    assert not any(s.fresh for s in rx.signals.values())  # everything ages out
