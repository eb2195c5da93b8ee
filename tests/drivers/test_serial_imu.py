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
