"""The systemd watchdog, fed from the firmware loop (entry point `core.sd_notify`).

systemd's WatchdogSec kills and restarts a firmware whose loop stopped: this plugin runs in
the WRITE phase, after the commands went out, so a ping proves a whole tick completed. It
says READY=1 at activate (the unit is Type=notify), WATCHDOG=1 every update (the slot's
`rate_hz` is the ping rate) and STOPPING=1 at deactivate.

sd_notify is a datagram on the unix socket named by $NOTIFY_SOCKET (a path, or an abstract
name starting with '@'); pure Python, no libsystemd. Without $NOTIFY_SOCKET (a run outside
systemd, a test, the simulator) every call is a no-op.

On the wall clock the ping an update asks for is sent by between_ticks(t), in the loop thread
while it waits for the next deadline, not in the tick: the send (~20-45 µs, most of it the GIL
handed to another thread while the socket call runs) no longer lands in every 10th tick. It is
still the loop that sends, so a loop that stops sends no more pings. The first ping (tick 0: no
wait before it) and a ping still unsent at the next update (a loop without spare time before its
deadlines) are sent in the update, as on the stepped clock, where there is no waiting.
"""

from __future__ import annotations

import os
import socket
from typing import Mapping

from pydantic import Field

from felfw.errors import ConfigError
from felfw.plugin import Phase, Plugin, PluginParams


def notify_address(env: Mapping[str, str] = os.environ) -> str | None:
    """$NOTIFY_SOCKET as a socket address ('@name' is Linux's abstract namespace), or None."""
    addr = env.get("NOTIFY_SOCKET")
    if not addr:
        return None
    return "\0" + addr[1:] if addr.startswith("@") else addr


def watchdog_period_s(env: Mapping[str, str] = os.environ, pid: int | None = None) -> float | None:
    """systemd's watchdog timeout for this process [s], or None when no watchdog is armed.

    WATCHDOG_PID, when set, names the process that must ping: any other process ignores it.
    """
    usec = env.get("WATCHDOG_USEC")
    if not usec:
        return None
    owner = env.get("WATCHDOG_PID")
    if owner and int(owner) != (os.getpid() if pid is None else pid):
        return None
    value = int(usec)
    return value / 1e6 if value > 0 else None


class SdNotifier:
    """One datagram socket to systemd, kept open; sends never block the tick."""

    def __init__(self, env: Mapping[str, str] = os.environ) -> None:
        self.address = notify_address(env)
        self.sent = 0
        self.errors = 0
        self.last_error: str | None = None
        self._sock: socket.socket | None = None
        if self.address is not None:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.setblocking(False)

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def send(self, state: str) -> bool:
        """True when systemd got the message; False when disabled or the send failed (counted)."""
        if self._sock is None:
            return False
        try:
            self._sock.sendto(state.encode(), self.address)
        except OSError as exc:  # systemd gone or its queue full: count it, the watchdog will judge
            self.errors += 1
            self.last_error = f"{type(exc).__name__}: {exc.strerror or exc}"
            return False
        self.sent += 1
        return True

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def notify(state: str, env: Mapping[str, str] = os.environ) -> bool:
    """A one-off sd_notify (READY=1, STOPPING=1, STATUS=...) for processes without a loop plugin."""
    notifier = SdNotifier(env)
    try:
        return notifier.send(state)
    finally:
        notifier.close()


class SystemdNotify(Plugin):
    """READY=1 at activate, WATCHDOG=1 each update, STOPPING=1 at deactivate."""

    class Params(PluginParams):
        min_pings_per_timeout: float = Field(
            2.0, ge=1.0, le=100.0,
            description="pings required within systemd's WatchdogSec; fewer is a config error [1]")
        status: bool = Field(True, description="also send STATUS= with the tick time at activate")

    phase = Phase.WRITE

    def configure(self) -> None:
        self.notifier = SdNotifier({} if self.ctx.dry_run else os.environ)  # dry: no socket
        self.enabled = self.notifier.enabled
        self.timeout_s = watchdog_period_s()
        self.ping_period_s = 1.0 / self.ctx.rate_hz
        if self.timeout_s is not None:
            needed = self.params.min_pings_per_timeout * self.ping_period_s
            if needed > self.timeout_s:
                raise ConfigError(
                    f"plugins.{self.name}.rate_hz = {self.ctx.rate_hz:g}: pings every {self.ping_period_s:g} s, "
                    f"but systemd's WatchdogSec is {self.timeout_s:g} s; need rate_hz >= "
                    f"{self.params.min_pings_per_timeout / self.timeout_s:g}")
        self._warned = False
        self.sent_between_ticks = 0
        self._ping_due = False  # an update asked for a ping that between_ticks has not sent yet
        self._waits = False  # the loop has waited for a deadline since activation (wall clock)

    def activate(self) -> None:
        self._ping_due = self._waits = False
        state = "READY=1"
        if self.params.status:
            state += f"\nSTATUS=felfw running {self.ctx.machine.machine.name}"
        self.notifier.send(state)

    def update(self, t: float, dt: float) -> None:
        if self.timeout_s is None:
            return
        if self._ping_due:  # the last one is still unsent: the loop did not wait since (no spare time)
            self._waits = False
        if self._waits:
            self._ping_due = True  # sent before the next tick
            return
        self._ping()

    def between_ticks(self, t: float) -> None:
        self._waits = True
        if self._ping_due:
            self._ping()
            self.sent_between_ticks += 1

    def _ping(self) -> None:
        self._ping_due = False
        if not self.notifier.send("WATCHDOG=1") and not self._warned:
            # Not a plugin failure: stopping the pings would get the firmware killed for a
            # full socket queue. systemd's own timeout is the judge of a dead loop.
            self._warned = True
            self.ctx.fault("sd_notify.send", f"watchdog ping failed: {self.notifier.last_error}", severity="warning")

    def deactivate(self) -> None:
        self.notifier.send("STOPPING=1")

    def report(self) -> dict:
        return {"enabled": self.enabled, "watchdog_s": self.timeout_s,
                "sent": self.notifier.sent, "errors": self.notifier.errors,
                "pings_between_ticks": self.sent_between_ticks}

    def close(self) -> None:
        notifier = getattr(self, "notifier", None)  # absent when configure failed before it
        if notifier is not None:
            notifier.close()
