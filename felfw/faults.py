"""Faults: raised by the core (plugin exceptions) and by plugins (watchdogs, drivers).

Each fault has a stable code (e.g. ``plugin.exception``, ``sensor.stale``), the plugin that
raised it, the tick and time, and a message. Every raise and clear is kept for the run's
report and handed to the bus (JSON on ``fel/{machine}/fault/{plugin}``) by a listener.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from typing import Callable

log = logging.getLogger("felfw.faults")


@dataclass
class Fault:
    code: str
    plugin: str
    tick: int
    t: float
    message: str
    severity: str = "error"
    active: bool = True

    def to_json(self) -> dict:
        return asdict(self)


class FaultLog:
    def __init__(self, max_records: int = 10000) -> None:
        self.tick = 0
        self.t = 0.0
        self.records: list[Fault] = []
        self.dropped = 0
        self.max_records = max_records
        self._active: dict[tuple[str, str], Fault] = {}
        self.active_keys = self._active.keys()  # (plugin, code) of each active fault, a live view
        self.listeners: list[Callable[[Fault], None]] = []

    def raise_fault(self, plugin: str, code: str, message: str, *, severity: str = "error") -> Fault | None:
        """Record a fault; a fault that is already active is not raised again (no flood)."""
        key = (plugin, code)
        if key in self._active:
            return None
        fault = Fault(code, plugin, self.tick, self.t, message, severity)
        self._active[key] = fault
        self._keep(fault)
        log.warning("fault %s from %s at tick %d: %s", code, plugin, self.tick, message)
        return fault

    def clear_fault(self, plugin: str, code: str) -> None:
        fault = self._active.pop((plugin, code), None)
        if fault is not None:
            cleared = Fault(code, plugin, self.tick, self.t, f"cleared: {fault.message}", fault.severity, False)
            self._keep(cleared)

    def is_active(self, plugin: str, code: str | None = None) -> bool:
        if code is None:
            return any(p == plugin for p, _ in self._active)
        return (plugin, code) in self._active

    def active(self) -> list[Fault]:
        return list(self._active.values())

    def raised(self) -> list[dict]:
        """What `felfw run --json` reports under 'faults': every raise, in order."""
        return [{"code": f.code, "plugin": f.plugin, "tick": f.tick, "t": f.t, "message": f.message}
                for f in self.records if f.active]

    def _keep(self, fault: Fault) -> None:
        if len(self.records) < self.max_records:
            self.records.append(fault)
        else:
            self.dropped += 1
        for listener in self.listeners:
            try:
                listener(fault)
            except Exception:  # a broken listener (bus) must not stop the firmware
                log.exception("fault listener failed")
