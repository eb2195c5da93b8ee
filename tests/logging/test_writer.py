"""MCAP writing: exact round trip, schemas, chunks closed by time, rotation by size and time."""

import json
import struct

import numpy as np
import pytest
from mcap.reader import make_reader

from felfw.bus.encoding import SIGNAL_STRUCT, decode_signal
from felfw.errors import UserError
from felfw.logbook.info import log_info
from felfw.logbook.reader import read_log
from felfw.logbook.schemas import CDR_LE_HEADER, LOGGER_STATUS_TOPIC, SIGNAL_MSG_DEFINITION, json_schema
from felfw.logbook.writer import LogOptions, RotatingLog, available_compression

from .helpers import FakeClock, add_sample

ROS2_TO_STRUCT = {"float64": "d", "uint64": "Q", "bool": "B"}


def _write_three_signals(path, n=2000, **opts):
    log = RotatingLog(path, LogOptions(**opts))
    rng = np.random.default_rng(7)
    truth = {}
    for name in ("theta1", "theta2", "p1a"):
        t = np.arange(1, n + 1) * 0.01
        v = rng.normal(size=n) * (1e6 if name == "p1a" else 1.0)
        valid = rng.random(n) > 0.05
        truth[name] = (t, v, np.arange(1, n + 1), valid)
    for k in range(n):
        for name, (t, v, s, ok) in truth.items():
            add_sample(log, name, t[k], v[k], int(s[k]), bool(ok[k]), unit="Pa" if name == "p1a" else "rad")
    log.finish()
    return truth


def test_signals_round_trip_bit_exact(tmp_path):
    path = tmp_path / "a.mcap"
    truth = _write_three_signals(path)
    log = read_log(path)
    assert log.complete
    for name, (t, v, s, ok) in truth.items():
        tr = log.signal(name)
        assert np.array_equal(tr.stamp, t) and np.array_equal(tr.value, v)
        assert np.array_equal(tr.seq, s) and np.array_equal(tr.valid, ok)
    assert log.signal("p1a").unit == "Pa" and log.signal("theta1").plane == "sig"


def test_the_ros2_schema_describes_the_bus_bytes(tmp_path):
    """The message is the CDR header + the untouched 25-byte bus payload, and the .msg fields
    (in order, with CDR's natural alignment) are exactly the bus struct."""
    fields = [ln.split("#")[0].split() for ln in SIGNAL_MSG_DEFINITION.splitlines() if ln.split("#")[0].strip()]
    assert [f[1] for f in fields] == ["stamp", "value", "seq", "valid"]
    fmt = "<" + "".join(ROS2_TO_STRUCT[f[0]] for f in fields)
    assert fmt == SIGNAL_STRUCT.format and struct.calcsize(fmt) == 25
    # every field sits at a multiple of its size: CDR needs no padding between them
    offsets = [0, 8, 16, 24]
    assert all(off % struct.calcsize(ROS2_TO_STRUCT[f[0]]) == 0 for off, f in zip(offsets, fields))

    path = tmp_path / "b.mcap"
    _write_three_signals(path, n=50)
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, msg in reader.iter_messages():
            if schema.name == "felfw/msg/Signal":
                assert (schema.encoding, channel.message_encoding) == ("ros2msg", "cdr")
                assert msg.data[:4] == CDR_LE_HEADER == b"\x00\x01\x00\x00"  # CDR, little-endian
                s = decode_signal(msg.data[4:])
                assert msg.sequence == s.seq and msg.publish_time == round(s.stamp * 1e9)


def test_json_channels_carry_a_jsonschema_and_json_objects(tmp_path):
    path = tmp_path / "c.mcap"
    log = RotatingLog(path)
    fault = {"code": "sensor.stale", "plugin": "imu", "tick": 3, "t": 0.03, "message": "x", "active": True}
    log.add("fel/rig/fault/imu", "fault", {"machine": "rig"}, 10, 10, 0, json.dumps(fault).encode())
    log.add(LOGGER_STATUS_TOPIC, "logger", {}, 11, 11, 0, b'{"written": 1}')
    log.finish()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    for ch in summary.channels.values():
        schema = summary.schemas[ch.schema_id]
        assert (schema.encoding, ch.message_encoding) == ("jsonschema", "json")
        doc = json.loads(schema.data)
        assert doc["type"] == "object" and doc["$schema"].startswith("https://json-schema.org/")
    assert json.loads(json_schema("fault"))["properties"]["code"]["type"] == "string"
    assert read_log(path).faults()[0]["code"] == "sensor.stale"


def test_a_chunk_closes_after_its_interval_even_when_small(tmp_path):
    clock = FakeClock()
    path = tmp_path / "d.mcap"
    log = RotatingLog(path, LogOptions(chunk_bytes=1 << 20, chunk_interval_s=0.5), clock=clock)
    sizes = []
    for cycle in range(5):
        for k in range(100):
            add_sample(log, "theta1", cycle + k * 1e-3, 1.0, cycle * 100 + k + 1)
        clock.now += 0.6
        log.housekeeping()
        sizes.append(log.current.size)
    log.finish()
    # 100 messages are ~6 kB, far below the 1 MiB size limit: only time closed these chunks
    assert all(b > a for a, b in zip(sizes, sizes[1:]))
    (report,) = read_log(path).files
    assert report.chunks == 5


def test_rotation_by_size_makes_self_contained_parts_without_loss(tmp_path):
    path = tmp_path / "rot.mcap"
    log = RotatingLog(path, LogOptions(chunk_bytes=16 * 1024, rotate_bytes=64 * 1024))
    n = 30000
    for k in range(1, n + 1):
        add_sample(log, "theta1", k * 1e-3, np.sin(k * 1e-3), k)
        add_sample(log, "p1a", k * 1e-3, 5e6, k, unit="Pa")
        if k % 500 == 0:
            log.housekeeping()
    log.finish()
    parts = sorted(tmp_path.glob("rot-*.mcap"))
    assert len(parts) >= 3 and not path.exists()
    ids, numbers = set(), []
    for p in parts:
        with open(p, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            assert summary is not None and all(c.schema_id in summary.schemas for c in summary.channels.values())
            meta = {m.name: m.metadata for m in reader.iter_metadata()}["felfw.log"]
        ids.add(meta["recording_id"])
        numbers.append(int(meta["part"]))
    assert len(ids) == 1 and numbers == list(range(len(parts)))
    # a part stays within one chunk (plus its indexes) of the limit
    assert max(p.stat().st_size for p in parts[:-1]) < 64 * 1024 + 64 * 1024
    info = log_info(read_log([path]))  # OUT.mcap finds its parts
    assert info["lost"] == 0 and info["signals"]["theta1"]["count"] == n and info["signals"]["p1a"]["count"] == n


def test_rotation_by_time(tmp_path):
    clock = FakeClock()
    path = tmp_path / "t.mcap"
    log = RotatingLog(path, LogOptions(rotate_s=10.0), clock=clock)
    for second in range(35):
        for k in range(10):
            add_sample(log, "theta1", second + k * 0.1, 0.0, second * 10 + k + 1)
        clock.now += 1.0
        log.housekeeping()
    log.finish()
    assert len(log.files) == 4  # 0-10, 10-20, 20-30, 30-35 s
    info = log_info(read_log(log.files))
    assert info["lost"] == 0 and info["signals"]["theta1"]["count"] == 350


def test_compression_and_path_checks(tmp_path):
    assert available_compression("zstd") == "zstd"
    assert available_compression("none") == "none"
    with pytest.raises(UserError, match="compression 'gzip'"):
        available_compression("gzip")
    with pytest.raises(UserError, match=r"must end in \.mcap"):
        RotatingLog(tmp_path / "x.log")
    with pytest.raises(UserError, match="does not exist"):
        RotatingLog(tmp_path / "nope" / "x.mcap")
    with pytest.raises(UserError, match="at least 64 KiB"):
        LogOptions(rotate_bytes=1000)


@pytest.mark.slow
def test_foxglove_libraries_read_and_decode_every_message(tmp_path):
    """Opt-in (installs Foxglove's MCAP readers from the npm registry): the log opens with
    @mcap/core's indexed reader and every sample decodes through Foxglove's ROS 2 CDR reader."""
    import shutil
    import subprocess
    from pathlib import Path

    if shutil.which("npm") is None or shutil.which("node") is None:
        pytest.fail("this check needs node and npm on the machine")
    work = tmp_path / "fg"
    work.mkdir()
    (work / "package.json").write_text('{"name": "felfw-foxglove-check", "private": true, "type": "module"}')
    subprocess.run(["npm", "install", "--silent", "--no-audit", "--no-fund", "@mcap/core@2", "@mcap/support@1",
                    "@foxglove/rosmsg@5", "@foxglove/rosmsg2-serialization@3"], cwd=work, check=True, timeout=600)
    shutil.copy(Path(__file__).with_name("foxglove_read.mjs"), work / "read.mjs")
    path = tmp_path / "fg.mcap"
    truth = _write_three_signals(path, n=3000)
    out = subprocess.run(["node", "read.mjs", str(path)], cwd=work, check=True, capture_output=True, text=True,
                         timeout=120)
    seen = json.loads(out.stdout)
    for name, (t, v, s, ok) in truth.items():
        topic = f"fel/rig/sig/{name}"
        assert seen["counts"][topic] == 3000 and seen["schemas"][topic] == "felfw/msg/Signal"
        assert seen["last"][topic] == {"stamp": t[-1], "value": v[-1], "seq": 3000, "valid": bool(ok[-1])}
