"""Xsens framing: decoding, resynchronisation, accounting, and a fuzz test (no exception, no false message)."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from felfw.drivers.xsens import (
    MID_MTDATA2,
    MID_MTDATA,
    PRECISION_FLOAT64,
    ImuSample,
    MTDataLayout,
    OrientationMode,
    XsensFrameParser,
    XsensStreamDecoder,
    encode_frame,
    encode_mtdata,
    encode_mtdata2,
    euler_to_quaternion,
)

DEG = math.pi / 180


def imu_sample(k: int, euler: bool = False) -> ImuSample:
    """A plausible tractor IMU reading that changes with k, so every message is distinct."""
    roll, pitch, yaw = 0.05 * math.sin(0.1 * k), -0.08 * math.cos(0.07 * k), 0.01 * k
    # rates stay within an MTi's +-2000 deg/s: the decoder rejects what no IMU can measure
    s = ImuSample(MID_MTDATA2, counter=k & 0xFFFF, rate_of_turn=(0.01 * (k % 1000), -0.02, 0.003 * (k % 1000)),
                  acceleration=(0.3, -0.1 * math.sin(k), 9.81))
    if euler:
        s.euler_rad = (roll, pitch, yaw)
    else:
        s.quaternion = euler_to_quaternion(roll, pitch, yaw)
    return s


def test_mtdata2_quaternion_roundtrip_gives_pitch_and_roll_in_rad():
    s = imu_sample(7)
    [got] = XsensStreamDecoder().feed(encode_mtdata2(s))
    roll, pitch = got.roll_pitch()
    assert abs(roll - 0.05 * math.sin(0.7)) < 1e-6
    assert abs(pitch + 0.08 * math.cos(0.49)) < 1e-6
    assert got.counter == 7
    assert max(abs(a - b) for a, b in zip(got.rate_of_turn, s.rate_of_turn)) < 1e-6
    assert abs(got.acceleration[2] - 9.81) < 1e-5


def test_mtdata2_euler_is_sent_in_degrees_and_decoded_to_rad():
    s = imu_sample(3, euler=True)
    frame = encode_mtdata2(s, precision=PRECISION_FLOAT64)
    # the wire carries degrees: the pitch float64 sits after the counter packet and the euler header
    [got] = XsensStreamDecoder().feed(frame)
    assert max(abs(a - b) for a, b in zip(got.euler_rad, s.euler_rad)) < 1e-12
    assert abs(math.degrees(got.euler_rad[1]) - math.degrees(s.euler_rad[1])) < 1e-10


def test_legacy_mtdata_layout_decodes_calibrated_data_and_euler():
    layout = MTDataLayout(calibrated=True, orientation=OrientationMode.EULER, sample_counter=True)
    s = imu_sample(11, euler=True)
    s.mid = MID_MTDATA
    frame = encode_mtdata(s, layout)
    assert frame[3] == layout.size == 36 + 12 + 2
    [got] = XsensStreamDecoder(layout).feed(frame)
    assert got.mid == MID_MTDATA and got.counter == 11
    assert abs(got.euler_rad[1] - s.euler_rad[1]) < 1e-6
    # the same bytes under a layout of another length are not a message
    other = XsensStreamDecoder(MTDataLayout(orientation=OrientationMode.QUATERNION))
    assert other.feed(frame) == [] and other.summary()["corrupt"] == 1


def test_extended_length_message_is_parsed():
    data = bytes(range(256)) * 2  # 512 bytes: needs the 2-byte length
    frame = encode_frame(0x42, data)
    assert frame[3] == 0xFF and (frame[4] << 8 | frame[5]) == 512
    parser = XsensFrameParser()
    got = parser.feed(frame[:100]) + parser.feed(frame[100:])
    assert [(f.mid, f.data) for f in got] == [(0x42, data)]


def test_checksum_failure_is_counted_and_the_next_message_found():
    good = [encode_mtdata2(imu_sample(k)) for k in range(3)]
    bad = bytearray(good[1])
    bad[10] ^= 0x40  # one flipped bit in the payload
    dec = XsensStreamDecoder()
    got = dec.feed(good[0] + bytes(bad) + good[2])
    assert [s.counter for s in got] == [0, 2]
    summary = dec.summary()
    assert summary["corrupt"] == 1 and summary["lost"] == 1 and summary["resyncs"] == 1


def test_truncated_message_does_not_swallow_the_next_one():
    frames = [encode_mtdata2(imu_sample(k)) for k in range(4)]
    stream = frames[0] + frames[1][:17] + frames[2] + frames[3]  # message 1 cut short
    dec = XsensStreamDecoder()
    got = []
    for i in range(0, len(stream), 5):  # arrives in small serial reads
        got += dec.feed(stream[i:i + 5])
    assert [s.counter for s in got] == [0, 2, 3]
    assert dec.summary()["lost"] == 1 and dec.summary()["corrupt"] >= 1


def test_resync_after_leading_garbage_with_false_preambles():
    garbage = bytes([0xFA, 0x00, 0xFA, 0xFF, 0x36, 0xFF, 0xFF, 0xFF, 0x13, 0xFA])
    frames = [encode_mtdata2(imu_sample(k)) for k in range(5)]
    dec = XsensStreamDecoder()
    got = dec.feed(garbage + b"".join(frames))
    assert [s.counter for s in got] == list(range(5))
    assert dec.summary()["resyncs"] == 1 and dec.summary()["lost"] == 0


def test_lost_messages_counted_from_the_packet_counter_across_wraparound():
    counters = [65533, 65534, 65535, 0, 3, 4]
    dec = XsensStreamDecoder()
    for c in counters:
        s = imu_sample(1)
        s.counter = c
        dec.feed(encode_mtdata2(s))
    assert dec.summary()["messages"] == 6 and dec.summary()["lost"] == 2


# --- fuzz ----------------------------------------------------------------------------------------

garbage_no_preamble = st.binary(max_size=60).map(lambda b: bytes(x for x in b if x != 0xFA))


@settings(max_examples=300, derandomize=True, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(st.binary(max_size=600), st.lists(st.integers(1, 64), max_size=20))
def test_fuzz_random_bytes_never_raise_and_every_message_is_a_real_frame(blob, cuts):
    """Arbitrary bytes in arbitrary chunks: no exception, and whatever comes out is a frame that
    really is in the input (a checksum-valid, well-formed byte run), not an artefact of the parser."""
    dec = XsensStreamDecoder()
    frames = []
    i = 0
    for c in cuts + [len(blob)]:
        frames += dec.parser.feed(blob[i:i + c])
        i += c
    dec.finish()
    for f in frames:
        assert encode_frame(f.mid, f.data) in blob
    assert dec.parser.stats.frames == len(frames)


@settings(max_examples=200, derandomize=True, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(st.lists(st.tuples(garbage_no_preamble, st.booleans(), st.integers(0, 60)), min_size=1, max_size=12),
       st.integers(1, 97))
def test_fuzz_truncated_packets_in_garbage_recover_every_whole_message(pieces, chunk):
    """Whole messages, truncated messages and garbage interleaved: exactly the whole messages come
    out, in order, with their values; the truncated ones are counted, never decoded."""
    stream = bytearray()
    sent = []
    for k, (garbage, whole, cut) in enumerate(pieces):
        stream += garbage
        frame = encode_mtdata2(imu_sample(k))
        if whole:
            stream += frame
            sent.append(k)
        else:
            stream += frame[:min(cut, len(frame) - 1)]
    # a last whole message; a truncated candidate before it may claim it with a bogus length,
    # which only more bytes or the end of the stream (finish) resolves
    last = len(pieces)
    stream += encode_mtdata2(imu_sample(last))
    sent.append(last)
    dec = XsensStreamDecoder()
    got = []
    for i in range(0, len(stream), chunk):
        got += dec.feed(bytes(stream[i:i + chunk]))
    got += dec.finish()
    assert [s.counter for s in got] == sent
    for s in got:
        assert s.rate_of_turn[0] == pytest.approx(0.01 * (s.counter % 1000), abs=1e-6)


def test_truncated_header_before_the_last_message_is_recovered_at_end_of_stream():
    """A message cut after its MID makes the next preamble (0xFA = 250) its length byte: the
    whole message behind it must still come out when the stream ends."""
    stream = encode_mtdata2(imu_sample(0))[:3] + encode_mtdata2(imu_sample(1))
    dec = XsensStreamDecoder()
    got = []
    for b in stream:
        got += dec.feed(bytes([b]))
    got += dec.finish()
    assert [s.counter for s in got] == [1] and dec.summary()["corrupt"] == 1


def test_physically_impossible_readings_are_corrupt_messages():
    """The 8-bit checksum lets 1 in 256 corrupt candidates through: what no IMU can measure
    (a non-unit quaternion, 50 rad/s, 30 g) is rejected as corrupt, not decoded."""
    bad = [imu_sample(1), imu_sample(2), imu_sample(3)]
    bad[0].quaternion = (0.9, 0.1, 0.0, 0.0)
    bad[1].rate_of_turn = (50.0, 0.0, 0.0)
    bad[2].acceleration = (0.0, 0.0, 300.0)
    dec = XsensStreamDecoder()
    got = dec.feed(b"".join(encode_mtdata2(s) for s in bad) + encode_mtdata2(imu_sample(4)))
    assert [s.counter for s in got] == [4] and dec.summary()["corrupt"] == 3


def test_long_noisy_stream_one_hour_like_the_thesis_count():
    """A 100 Hz stream with line noise: ~1 of 1000 messages hit by a burst. Every intact message is
    decoded, every hit one is lost (and counted), and nothing made up comes out."""
    rng = random.Random(6)
    stream = bytearray()
    hit = set()
    n = 5000
    for k in range(n):
        frame = bytearray(encode_mtdata2(imu_sample(k)))
        if rng.random() < 0.001 or k in (17, 4000):
            pos = rng.randrange(len(frame))
            frame[pos] = (frame[pos] + rng.randrange(1, 256)) & 0xFF
            hit.add(k)
        stream += frame
    dec = XsensStreamDecoder()
    got = dec.feed(bytes(stream))
    assert [s.counter for s in got] == [k for k in range(n) if k not in hit]
    assert dec.summary()["lost"] == len(hit)


def test_cli_imu_decode_reports_counts_and_first_last_fields(tmp_path, capsys):
    import json

    from felfw.cli.main import main

    frames = [encode_mtdata2(imu_sample(k)) for k in range(50)]
    bad = bytearray(frames[20])
    bad[-1] ^= 0xFF
    capture = tmp_path / "imu.bin"
    capture.write_bytes(b"\x00\x11garbage" + b"".join(frames[:20]) + bytes(bad) + b"".join(frames[21:]) + frames[0][:9])
    with pytest.raises(SystemExit) as e:
        main(["imu", "decode", str(capture), "--json"])
    out = capsys.readouterr().out
    assert e.value.code == 0
    rep = json.loads(out)
    assert rep["messages"] == 49 and rep["corrupt"] == 2 and rep["resyncs"] == 2 and rep["lost"] == 1
    assert rep["first"]["counter"] == 0 and rep["last"]["counter"] == 49
    assert rep["last"]["kind"] == "MTData2"
    assert len(rep["last"]["quaternion"]) == 4
    assert rep["last"]["rate_of_turn_rad_s"][0] == pytest.approx(0.49, abs=1e-6)
    assert rep["last"]["acceleration_m_s2"][2] == pytest.approx(9.81, abs=1e-5)
    with pytest.raises(SystemExit) as e:
        main(["imu", "decode", str(tmp_path / "missing.bin"), "--json"])
    assert e.value.code == 2 and "no such file" in capsys.readouterr().err
