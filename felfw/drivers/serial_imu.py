"""A pyserial reader thread around the Xsens stream decoder.

The thread owns the port: it reads whatever bytes arrived, feeds the decoder and keeps the
newest sample with its host receive time (time.monotonic(), s). The firmware's tick never
blocks on the port; it takes `latest()` and judges freshness itself. A port that fails (cable
pulled, USB adapter gone) is reported in `error` and reopened every `reopen_s` until stop().
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable

import serial

from felfw.drivers.xsens import ImuSample, MTDataLayout, XsensStreamDecoder


@dataclass(frozen=True)
class ReceivedSample:
    sample: ImuSample
    received_s: float  # time.monotonic() when the message's last byte was read
    seq: int  # +1 per decoded message since start


class SerialImuReader:
    def __init__(self, port: str, baudrate: int = 115200, layout: MTDataLayout | None = None,
                 read_timeout_s: float = 0.02, reopen_s: float = 0.5,
                 on_sample: Callable[[ReceivedSample], None] | None = None) -> None:
        self.port = port
        self.baudrate = baudrate
        self.read_timeout_s = read_timeout_s
        self.reopen_s = reopen_s
        self._on_sample = on_sample
        self._stream = XsensStreamDecoder(layout)
        self._lock = threading.Lock()
        self._latest: ReceivedSample | None = None
        self._seq = 0
        self._stop = threading.Event()
        self._opened = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: str | None = None  # the last port error, None while the port works
        self.bytes_read = 0
        self.reopens = 0

    def start(self) -> "SerialImuReader":
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"imu-{self.port}", daemon=True)
            self._thread.start()
        return self

    def wait_open(self, timeout_s: float) -> bool:
        return self._opened.wait(timeout_s)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def __enter__(self) -> "SerialImuReader":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def latest(self) -> ReceivedSample | None:
        with self._lock:
            return self._latest

    def summary(self) -> dict:
        with self._lock:
            out = self._stream.summary()
        out.update(bytes_read=self.bytes_read, reopens=self.reopens, error=self.error)
        return out

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                with serial.Serial(self.port, self.baudrate, timeout=self.read_timeout_s) as port:
                    self.error = None
                    self._opened.set()
                    self._read_loop(port)
            except (serial.SerialException, OSError) as exc:
                self.error = f"IMU serial port {self.port}: {exc}"
                self._opened.clear()
                self.reopens += 1
                self._stop.wait(self.reopen_s)

    def _read_loop(self, port: serial.Serial) -> None:
        while not self._stop.is_set():
            chunk = port.read(max(1, port.in_waiting))
            if not chunk:
                continue
            now = time.monotonic()
            self.bytes_read += len(chunk)
            with self._lock:
                received = []
                for s in self._stream.feed(chunk):
                    self._seq += 1
                    received.append(ReceivedSample(s, now, self._seq))
                if received:
                    self._latest = received[-1]
            if self._on_sample is not None:
                for r in received:
                    self._on_sample(r)
