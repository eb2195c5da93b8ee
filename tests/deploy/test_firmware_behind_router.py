"""The firmware as the cab runs it: `felfw run` on the wall clock, a Zenoh client of the felfw
router with its rendered credentials, under a stand-in for systemd's notify socket.

A tool (its own credentials) reads the firmware's commands and catalogue through the router,
and gets nothing from the param queryable, where a get could carry a set.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading

import yaml

from felfw.bus.encoding import decode_signal
from tests.deploy.conftest import open_client, wait_for

MACHINE = "cabtest"
JOY_BOOM = 0.3


class NotifySocket:
    """systemd's side of NOTIFY_SOCKET, read on a thread (the firmware runs in real time here)."""

    def __init__(self, path: str) -> None:
        self.messages: list[str] = []
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(path)
        self.sock.settimeout(0.1)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.messages.append(self.sock.recv(4096).decode())
            except socket.timeout:
                pass

    def close(self) -> list[str]:
        self._stop.set()
        self._thread.join()
        self.sock.close()
        return self.messages


def test_firmware_is_ready_feeds_the_watchdog_and_tools_only_read(tmp_path, router, zenoh_configs):
    layer = tmp_path / "cab-test.yaml"
    layer.write_text(yaml.safe_dump({
        "machine": {"name": MACHINE},
        "bus": {"config_file": str(zenoh_configs["firmware"])},
        "plugins": {
            "joy_boom": {"type": "core.constant", "params": {"signal": "joy_boom", "value": JOY_BOOM}},
            "joy_tool": {"type": "core.constant", "params": {"signal": "joy_tool", "value": 0.0}},
            "control": {"type": "core.manual"},
            "watchdog": {"type": "core.sd_notify", "rate_hz": 10},
        },
    }))
    notify = NotifySocket(str(tmp_path / "notify"))
    tool = open_client(zenoh_configs["tool"])
    u1: list[float] = []
    sub = tool.declare_subscriber(f"fel/{MACHINE}/cmd/u1", lambda s: u1.append(decode_signal(s.payload.to_bytes()).value))
    env = {**os.environ, "NOTIFY_SOCKET": str(tmp_path / "notify"), "WATCHDOG_USEC": "1000000"}
    env.pop("WATCHDOG_PID", None)
    firmware = subprocess.Popen([sys.executable, "-m", "felfw.cli.main", "run", "-c", str(layer), "--duration", "6",
                                 "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert wait_for(lambda: len(u1) >= 10, timeout=30), "no u1 from the firmware through the router"

        def replies(key, payload=None):
            return [r.ok.payload.to_bytes() for r in tool.get(key, payload=payload, timeout=2.0) if r.ok is not None]

        meta = replies(f"fel/{MACHINE}/meta")
        param = replies(f"fel/{MACHINE}/param/control", b'{"set": {"joystick_timeout_s": 1.0}}')
        out, err = firmware.communicate(timeout=60)
    finally:
        if firmware.poll() is None:
            firmware.kill()
            firmware.wait()
        sub.undeclare()
        tool.close()
        messages = notify.close()
    assert firmware.returncode == 0, err
    report = json.loads(out)
    catalogue = json.loads(meta[0]) if meta else {}
    assert {s["name"] for s in catalogue.get("signals", [])} >= {"joy_boom", "joy_tool", "u1", "u2"}
    assert param == []  # the ACL drops a tool's query on param/**: no reply, no change
    assert max(u1) == JOY_BOOM  # the lift command the firmware computed, read by the tool
    assert messages[0].startswith("READY=1") and messages[-1] == "STOPPING=1"
    pings = messages.count("WATCHDOG=1")
    calls = report["plugins"]["watchdog"]["calls"]
    assert pings == calls and calls >= 30  # one ping per 10 Hz update over ~6 s of loop
    between = report["watchdog"].pop("pings_between_ticks")
    assert report["watchdog"] == {"enabled": True, "watchdog_s": 1.0, "sent": pings + 2, "errors": 0}
    # on the wall clock an update's ping goes out while the loop waits for its next deadline (not
    # in the tick): all but tick 0's, and any the loop had no spare time for
    assert calls - 3 <= between <= calls - 1
