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


# --- the compiled frame layouts against cantools ------------------------------------------------

# Every kind of signal cantools can lay out in a plain frame, beyond the loader DBC's: Motorola
# (big-endian) signed and odd-length ones crossing bytes, Intel ones at odd offsets, an integer
# scale with an offset (cantools' exact integer division), choices, IEEE float32/float64.
LAYOUT_DBC = """VERSION ""
NS_ :
BS_:
BU_: A B
BO_ 300 Mixed: 8 A
 SG_ m_signed : 7|12@0- (0.5,-3) [-1000|1000] "" B
 SG_ m_odd : 11|7@0+ (1,0) [0|127] "" B
 SG_ i_odd : 29|11@1- (0.01,0.25) [-10|10] "" B
 SG_ i_int : 40|9@1+ (4,-100) [-100|1944] "" B
 SG_ i_bit : 49|1@1+ (1,0) [0|1] "" B
 SG_ m_choice : 55|6@0+ (1,0) [0|63] "" B
BO_ 301 Floats: 8 A
 SG_ f32 : 0|32@1- (1,0) [-1e30|1e30] "" B
 SG_ f32m : 39|32@0- (2,1) [-1e30|1e30] "" B
BO_ 302 Double: 8 A
 SG_ f64 : 7|64@0- (1,0) [-1e300|1e300] "" B
VAL_ 300 m_choice 0 "off" 1 "on" ;
SIG_VALTYPE_ 301 f32 : 1;
SIG_VALTYPE_ 301 f32m : 1;
SIG_VALTYPE_ 302 f64 : 2;
"""


def _messages():
    import cantools

    from felfw.drivers.can_codec import DBC_NAME
    from felfw.config.loader import deploy_dir

    return (list(cantools.database.load_file(str(deploy_dir() / DBC_NAME), strict=True).messages)
            + list(cantools.database.load_string(LAYOUT_DBC, "dbc", strict=True).messages))


def _payloads(length: int, rng) -> list[bytes]:
    edge = [bytes(length), b"\xff" * length, b"\x80" * length, b"\x7f" * length, b"\x01" * length,
            bytes(range(1, length + 1)), b"\x55" * length, b"\xaa" * length]
    return edge + [rng.randbytes(length) for _ in range(400)]


def _same(a, b) -> bool:
    """Equal and of the same kind: ints alike, floats bit for bit (NaN payloads included)."""
    import struct

    if isinstance(a, float) or isinstance(b, float):
        return isinstance(a, float) and isinstance(b, float) and struct.pack(">d", a) == struct.pack(">d", b)
    return type(a) is type(b) and a == b


def test_frame_layouts_decode_every_payload_exactly_as_cantools():
    import random

    from felfw.drivers.can_codec import FrameLayout

    rng = random.Random(17)
    for msg in _messages():
        layout = FrameLayout(msg, msg.name)
        assert layout.names == tuple(s.name for s in msg.signals)
        for data in _payloads(msg.length, rng):
            want = msg.decode(data, decode_choices=False)
            got = layout.decode(data)
            assert all(_same(want[n], v) for n, v in zip(layout.names, got)), (msg.name, data.hex(), want, got)


def test_frame_layouts_encode_exactly_as_cantools():
    """Physical values across each signal's whole raw range, its ends and half-way roundings."""
    import random

    from felfw.drivers.can_codec import FrameLayout

    rng = random.Random(18)
    for msg in _messages():
        layout = FrameLayout(msg, msg.name)
        for k in range(400):
            values = {}
            for s in msg.signals:
                if s.conversion.is_float:
                    values[s.name] = rng.choice([0.0, -0.0, 1.5, -2.25, rng.uniform(-1e6, 1e6)])
                    continue
                lo, hi = (-(1 << (s.length - 1)), (1 << (s.length - 1)) - 1) if s.is_signed else (0, (1 << s.length) - 1)
                raw = (lo, hi, 0)[k] if k < 3 else rng.randint(lo, hi)
                frac = rng.choice([0.0, 0.5, 0.49999, -0.5, rng.uniform(-0.5, 0.5)]) if lo < raw < hi else 0.0
                values[s.name] = (raw + frac) * s.scale + s.offset
            want = msg.encode(values, scaling=True, strict=False)
            got = layout.encode([values[n] for n in layout.names])
            assert got == want, (msg.name, values, want.hex(), got.hex())


def test_frame_layout_refuses_a_raw_value_that_does_not_fit(db):
    layout = db.frame("ValveCommand").layout
    with pytest.raises(ValueError, match="u1"):
        layout.encode([3.3, 0.0, 0, 0])  # 33000 does not fit int16


def test_multiplexed_frames_are_refused_at_load(tmp_path):
    dbc = tmp_path / "mux.dbc"
    dbc.write_text('VERSION ""\nNS_ :\nBS_:\nBU_: A FELFW\nBO_ 200 Mux: 8 A\n'
                   ' SG_ sel M : 0|8@1+ (1,0) [0|3] "" FELFW\n SG_ a m0 : 8|16@1+ (1,0) [0|10] "" FELFW\n'
                   'BA_DEF_ BO_ "GenMsgCycleTime" INT 0 10000;\nBA_ "GenMsgCycleTime" BO_ 200 10;\n')
    with pytest.raises(ConfigError, match="Mux: multiplexed"):
        CanDatabase(dbc)


def _frame_by_cantools(db, frame, values_si, counter):
    """encode(clamp=True)'s (id, data) built apart from its kernels: the clamped values in the
    DBC's units by cantools' encode_message, the checksum by crc8_j1850 over the id's two low bytes
    and the other data bytes (docs/can.md)."""
    spec = db.frame(frame)
    phys = {s.name: min(max(values_si[s.name], s.minimum_si), s.maximum_si) / s.to_si for s in spec.signals}
    if spec.protected:
        phys |= {"alive_counter": counter, "checksum": 0}
    data = bytearray(db.db.encode_message(spec.frame_id, phys, scaling=True, strict=False))
    if spec.protected:
        at = spec.checksum_byte
        data[at] = crc8_j1850(spec.frame_id.to_bytes(2, "little") + data[:at] + data[at + 1:])
    return spec.frame_id, bytes(data)


def test_struct_packed_frames_are_cantools_frames_with_their_counters_and_errors(db):
    """encode's struct path (every frame but JoystickState, whose 1-bit flag takes the layout's
    shifts) gives cantools' bytes and the J1850 checksum, byte for byte, clamped and not: the
    range ends, beyond them, the rounding halves of the 1e-4 raw step, signed zero, NaN and
    infinity (the same ValueError, the counter not stepped); the alive counter carries on."""
    import random

    rng = random.Random(17)
    edges = [math.nan, math.inf, -math.inf, -1.0, 1.0, -1.0000001, 1.0000001, 0.0, -0.0, 5e-5, -5e-5, 1.5e-4,
             0.99995, -0.99995, 1e300, -1e300, 5e-324, 3]
    values = edges + [rng.uniform(-1.2, 1.2) for _ in range(300)] + [round(rng.uniform(-1, 1), 4) + 5e-5 for _ in range(300)]
    tx = CanTransmitter(db)
    packed = [name for name in db.by_name if tx.packs_with_struct(name)]
    assert sorted(packed) == sorted(set(db.by_name) - {"JoystickState"})
    for frame in packed:
        spec = db.frame(frame)
        lo, hi = spec.signals[0].minimum_si, spec.signals[0].maximum_si
        scaled = [lo + (v + 1.2) / 2.4 * (hi - lo) if math.isfinite(v) and frame != "ValveCommand" else v for v in values]
        counter, outcomes = -1, 0
        for i, a in enumerate(scaled):
            for b in (scaled[(7 * i) % len(scaled)], edges[i % len(edges)]):
                given = {s.name: v for s, v in zip(spec.signals, (a, b))}
                for clamp in (True, False):
                    refused = [f"{frame}: {s.name} = {v}" if not math.isfinite(v) else f"{frame}: {s.name} = {v:.6g} outside"
                               for s, v in zip(spec.signals, given.values())
                               if not math.isfinite(v) or not (clamp or s.minimum_si <= v <= s.maximum_si)]
                    if refused:  # the first signal that is refused, in the frame's order
                        with pytest.raises(ValueError) as got:
                            tx.encode(frame, given, clamp=clamp)
                        assert str(got.value).startswith(refused[0])
                        continue
                    counter = (counter + 1) % 16 if spec.protected else 0
                    assert tx.encode(frame, given, clamp=clamp) == _frame_by_cantools(db, frame, given, counter)
                    outcomes += 1
        assert outcomes > 1000


def test_a_frame_whose_range_does_not_fit_its_bits_is_encoded_by_the_layout_and_refused_beyond(tmp_path):
    # whole little-endian bytes and a linear conversion, so the struct path would take it, but the
    # DBC's range [0|150] of an 8-bit field at 0.5 a bit lets encode through values whose raw
    # cannot be packed:
    # the layout's shifts encode it, and refuse with its own "does not fit" what overflows
    dbc = tmp_path / "wide.dbc"
    dbc.write_text('VERSION ""\nNS_ :\nBS_:\nBU_: A FELFW\nBO_ 200 Wide: 2 A\n'
                   ' SG_ x : 0|8@1+ (0.5,0) [0|150] "" FELFW\n SG_ y : 8|8@1+ (0.5,0) [0|100] "" FELFW\n'
                   'BA_DEF_ BO_ "GenMsgCycleTime" INT 0 10000;\nBA_ "GenMsgCycleTime" BO_ 200 10;\n')
    wide = CanDatabase(dbc)
    tx = CanTransmitter(wide)
    assert not tx.packs_with_struct("Wide")
    assert tx.encode("Wide", {"x": 100.0, "y": 7.5}) == (200, bytes([200, 15]))
    assert tx.encode("Wide", {"x": 100.0, "y": 7.5}) == (200, bytes(wide.db.encode_message(200, {"x": 100, "y": 7.5})))
    with pytest.raises(ValueError, match="x"):
        tx.encode("Wide", {"x": 145.0, "y": 7.5})  # inside the DBC's range, not inside 8 bits
