"""The systemd watchdog plugin (core.sd_notify) against a stand-in for systemd's notify socket."""

from __future__ import annotations

import os
import socket

import pytest

from felfw.config import load_config
from felfw.errors import ConfigError
from felfw.runtime import run, run_stepped


class FakeSystemd:
    """A unix datagram socket standing in for systemd's NOTIFY_SOCKET.

    Linux queues only ~10 datagrams on an unread socket and a stepped run makes hundreds of
    ticks per millisecond, so the test drains it after every tick, as systemd would read it
    between two real ticks.
    """

    def __init__(self, address: str) -> None:
        self.messages: list[str] = []
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(address)
        self.sock.setblocking(False)

    def drain(self, *_tick) -> None:
        while True:
            try:
                self.messages.append(self.sock.recv(4096).decode())
            except BlockingIOError:
                return

    def close(self) -> list[str]:
        self.drain()
        self.sock.close()
        return self.messages


def run_with(systemd: FakeSystemd, cfg, duration_s: float):
    return run(cfg, duration_s, realtime=False, bus=False, on_started=lambda sched: sched.after_tick.append(systemd.drain))


def watchdog_config(rate_hz: float):
    return load_config(overrides={"plugins": {"watchdog": {"type": "core.sd_notify", "rate_hz": rate_hz}}})


@pytest.mark.parametrize("abstract", [False, True], ids=["path", "abstract"])
def test_ready_then_a_ping_per_update_then_stopping(tmp_path, monkeypatch, abstract):
    if abstract:
        name = f"felfw-test-notify-{os.getpid()}-{id(tmp_path)}"
        address, env = "\0" + name, "@" + name
    else:
        address = env = str(tmp_path / "notify")
    systemd = FakeSystemd(address)
    monkeypatch.setenv("NOTIFY_SOCKET", env)
    monkeypatch.setenv("WATCHDOG_USEC", "500000")  # WatchdogSec=0.5
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    try:
        result = run_with(systemd, watchdog_config(10), 3.0)  # 100 Hz loop, pings at 10 Hz
    finally:
        messages = systemd.close()
    pings = messages.count("WATCHDOG=1")
    assert messages[0].startswith("READY=1\n")
    assert messages[-1] == "STOPPING=1"
    assert pings == 30  # 3 s x 10 Hz: one ping per update, never one per tick or fewer
    assert result.report["watchdog"] == {"enabled": True, "watchdog_s": 0.5, "sent": pings + 2, "errors": 0,
                                         "pings_between_ticks": 0}  # stepped: nothing waits, each update sends


def test_a_ping_rate_too_low_for_watchdogsec_is_a_config_error(tmp_path, monkeypatch):
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "notify"))
    monkeypatch.setenv("WATCHDOG_USEC", "1000000")  # WatchdogSec=1: at 1 Hz one late tick kills us
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    with pytest.raises(ConfigError, match=r"plugins\.watchdog\.rate_hz = 1: .* need rate_hz >= 2") as err:
        run_stepped(watchdog_config(1), 1.0)
    assert "\n" not in str(err.value)


def test_outside_systemd_it_is_a_no_op(monkeypatch):
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    monkeypatch.delenv("WATCHDOG_USEC", raising=False)
    report = run_stepped(watchdog_config(10), 1.0).report["watchdog"]
    assert report == {"enabled": False, "watchdog_s": None, "sent": 0, "errors": 0, "pings_between_ticks": 0}


def test_a_watchdog_meant_for_another_process_is_not_fed(tmp_path, monkeypatch):
    systemd = FakeSystemd(str(tmp_path / "notify"))
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "notify"))
    monkeypatch.setenv("WATCHDOG_USEC", "500000")
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid() + 1))  # e.g. the venv's wrapper, not us
    try:
        run_with(systemd, watchdog_config(10), 1.0)
    finally:
        messages = systemd.close()
    assert messages.count("WATCHDOG=1") == 0 and messages[0].startswith("READY=1")


def test_on_the_wall_clock_the_ping_leaves_before_the_next_tick_and_stops_with_the_loop(tmp_path, monkeypatch):
    """Each update's ping is sent while the loop waits for its next deadline (not in the tick), one
    per update; a loop that stalls for 0.6 s sends nothing meanwhile (systemd would kill it)."""
    import threading
    import time

    from felfw.plugin import Phase, Plugin
    from felfw.registry import register_type

    class Stall(Plugin):
        phase = Phase.UPDATE

        def update(self, t, dt):
            if round(t * 100) == 50:
                time.sleep(0.6)

    register_type("test.stall", Stall)
    address = str(tmp_path / "notify")
    systemd = FakeSystemd(address)
    monkeypatch.setenv("NOTIFY_SOCKET", address)
    monkeypatch.setenv("WATCHDOG_USEC", "2000000")
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    arrivals: list[float] = []
    stop = threading.Event()

    def listen() -> None:  # systemd's side: reads as the pings come
        while not stop.is_set():
            n = len(systemd.messages)
            systemd.drain()
            arrivals.extend([time.monotonic()] * (len(systemd.messages) - n))
            time.sleep(0.002)

    reader = threading.Thread(target=listen, daemon=True)
    reader.start()
    cfg = load_config(overrides={"bus": {"enabled": False}, "plugins": {
        "watchdog": {"type": "core.sd_notify", "rate_hz": 10}, "stall": {"type": "test.stall"}}})
    try:
        result = run(cfg, 1.5, realtime=True, bus=False)
    finally:
        stop.set()
        reader.join(2.0)
        messages = systemd.close()
    rep = result.report["watchdog"]
    updates = result.report["plugins"]["watchdog"]["calls"]
    pings = [a for a, m in zip(arrivals, messages) if m == "WATCHDOG=1"]
    # one per update (the last update's may still wait for a tick that never comes: STOPPING=1 follows)
    assert updates - 1 <= messages.count("WATCHDOG=1") == rep["sent"] - 2 <= updates
    assert rep["pings_between_ticks"] >= updates - 3  # not tick 0's, nor the one after the stall
    assert max(b - a for a, b in zip(pings, pings[1:])) >= 0.55  # the stall: no ping while the loop stood
