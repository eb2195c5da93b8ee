"""The pyserial reader on a pseudo-terminal pair standing in for the IMU's RS232 port."""

from __future__ import annotations

import os
import threading
import tty

from felfw.drivers.serial_imu import SerialImuReader
from felfw.drivers.xsens import encode_mtdata2

from tests.drivers.test_xsens import imu_sample


def test_reader_thread_decodes_a_noisy_stream_from_a_pty():
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    n = 300
    done = threading.Event()
    seen = []

    def on_sample(r):
        seen.append(r.sample.counter)
        if r.sample.counter == n - 1:
            done.set()

    try:
        with SerialImuReader(path, baudrate=115200, on_sample=on_sample) as reader:
            assert reader.wait_open(5.0), reader.error
            stream = bytearray(b"\x00\xfa\x13garbage")
            for k in range(n):
                frame = bytearray(encode_mtdata2(imu_sample(k)))
                if k in (50, 51, 200):
                    frame[8] ^= 0x01  # line noise: these three are lost
                stream += frame
            for i in range(0, len(stream), 64):  # written in bursts like a UART FIFO
                os.write(master, bytes(stream[i:i + 64]))
            assert done.wait(10.0), f"reader saw {len(seen)} messages: {reader.summary()}"
            latest = reader.latest()
            summary = reader.summary()
    finally:
        os.close(master)
        os.close(slave)
    assert seen == [k for k in range(n) if k not in (50, 51, 200)]
    assert latest.sample.counter == n - 1 and latest.seq == n - 3
    assert summary["lost"] == 3 and summary["corrupt"] == 3 and summary["error"] is None


def test_missing_port_is_reported_not_raised():
    reader = SerialImuReader("/dev/does-not-exist-imu", reopen_s=0.05)
    with reader:
        assert not reader.wait_open(0.3)
    assert reader.latest() is None
    assert "does-not-exist-imu" in reader.error and reader.reopens >= 1


def test_imu_plugin_publishes_pitch_roll_rates_and_invalidates_when_the_stream_stops():
    import math
    import time

    from felfw.config import load_config
    from felfw.drivers.xsens import euler_to_quaternion
    from felfw.scheduler import Scheduler

    master, slave = os.openpty()
    tty.setraw(slave)
    cfg = load_config("RL-80", "bucket-200", overrides={"bus": {"enabled": False}, "plugins": {
        "imu": {"type": "imu.xsens", "params": {"port": os.ttyname(slave), "timeout_s": 0.05,
                                                "pitch_offset_deg": 1.0}}}})
    sched = Scheduler(cfg)
    sched.start()
    plugin = sched.slots["imu"].plugin
    try:
        assert plugin.reader.wait_open(5.0)
        s = imu_sample(3)
        s.quaternion = euler_to_quaternion(0.02, 0.1, 1.2)  # roll, pitch, yaw (rad)
        os.write(master, encode_mtdata2(s))
        deadline = time.monotonic() + 5.0
        while plugin.reader.latest() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        sched.step(0)
        sig = sched.signals
        # Xsens pitch +0.1 rad about y-left dips the nose: felfw's nose-up pitch is -0.1 rad, less the mounting
        assert abs(sig["pitch"].value - (-0.1 - math.radians(1.0))) < 1e-6 and sig["pitch"].valid
        assert abs(sig["roll"].value - 0.02) < 1e-6
        assert abs(sig["imu_wx"].value - 0.03) < 1e-6 and abs(sig["imu_az"].value - 9.81) < 1e-5
        time.sleep(0.08)  # the IMU falls silent for longer than timeout_s
        sched.step(1)
        assert not sig["pitch"].valid and not sig["imu_wx"].valid
        assert any(f.code == "imu.timeout" for f in sched.faults.active())
        seq = plugin.reader.latest().seq
        os.write(master, encode_mtdata2(imu_sample(4)))  # the stream is back: the fault clears, once
        deadline = time.monotonic() + 5.0
        while plugin.reader.latest().seq == seq and time.monotonic() < deadline:
            time.sleep(0.005)
        sched.step(2)
        assert sig["imu_wx"].valid and not sched.faults.active()
        assert [(f.code, f.active) for f in sched.faults.records if f.plugin == "imu"] == [("imu.timeout", True),
                                                                                          ("imu.timeout", False)]
    finally:
        sched.stop()
        os.close(master)
        os.close(slave)
