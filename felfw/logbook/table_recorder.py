"""The in-process logger's engine: signal-table changes and faults -> the background recorder.

Once a tick, :meth:`TableRecorder.sample` compares each logged signal's ``seq`` with the one
it saw last and hands the changed ones to the queue as one item (a tuple per signal); the
writer thread encodes them exactly as the bus does (felfw/bus/encoding.py), on the same
topics (felfw/bus/keys.py), so a log from the plugin and one from ``felfw log record`` read
the same. A signal written more than once between two samples shows as a sequence gap.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any, Callable, Sequence

from felfw.bus.encoding import encode_json, encode_signal
from felfw.bus.keys import fault_key, meta_key, signal_key
from felfw.logbook.bus_recorder import stamp_ns
from felfw.logbook.recorder import DEFAULT_CAPACITY, BackgroundRecorder
from felfw.logbook.schemas import signal_message
from felfw.logbook.writer import LogOptions, RotatingLog, check_log_path
from felfw.signals import Signal


class TableItemHandler:
    """Queue items -> log messages, on the writer thread.

    ``("tick", log_ns, [(index, stamp, value, seq, valid), ...])`` or
    ``("json", topic, kind, log_ns, payload)``.
    """

    def __init__(self, machine: str, signals: Sequence[Signal]) -> None:
        self._topics = [signal_key(machine, s.plane, s.name) for s in signals]
        self._meta = [{"name": s.name, "plane": s.plane, "unit": s.unit, "machine": machine} for s in signals]
        self._machine_meta = {"machine": machine}
        self.samples = 0
        self.events = 0

    def counters(self) -> dict[str, int]:
        return {"signals": self.samples, "events": self.events}

    def handle(self, log: RotatingLog, item: tuple) -> int:
        if item[0] == "tick":
            _, log_ns, changes = item
            topics, metas = self._topics, self._meta
            for i, stamp, value, seq, valid in changes:
                payload = encode_signal(stamp, value, seq, valid)
                log.add(topics[i], "signal", metas[i], log_ns, stamp_ns(stamp), seq & 0xFFFFFFFF,
                        signal_message(payload))
            self.samples += len(changes)
            return len(changes)
        _, topic, kind, log_ns, payload = item
        log.add(topic, kind, self._machine_meta, log_ns, log_ns, 0, payload)
        self.events += 1
        return 1


class TableRecorder:
    """Logs chosen signals of a signal table, and faults, to MCAP without ever blocking."""

    def __init__(
        self,
        path: str,
        machine: str,
        signals: Sequence[Signal],
        options: LogOptions | None = None,
        capacity: int = DEFAULT_CAPACITY,
        metadata: dict[str, str] | None = None,
        wall_ns: Callable[[], int] = time.time_ns,
        write: Callable[[int, memoryview], int] = os.write,  # tests make the disk fail through this
    ) -> None:
        self.path = str(check_log_path(path))
        self.machine = machine
        self._signals = list(signals)
        self._last = [s.seq for s in self._signals]
        self._wall_ns = wall_ns
        self._epoch_ns: int | None = None
        self.handler = TableItemHandler(machine, self._signals)
        meta = {"machine": machine, "source": "plugin", **(metadata or {})}
        opts = options or LogOptions()
        self.recorder = BackgroundRecorder(
            lambda health: RotatingLog(self.path, opts, meta, health=health, write=write),
            self.handler, capacity=capacity, wall_ns=wall_ns)

    def start(self, catalogue: dict[str, Any] | None = None) -> "TableRecorder":
        self.recorder.start()
        if catalogue is not None:
            now = self._wall_ns()
            self.recorder.offer(("json", meta_key(self.machine), "meta", now, encode_json(catalogue)))
        return self

    def log_ns(self, t: float) -> int:
        """Tick time t (s) as log time: wall-clock ns at the first sample + t."""
        if self._epoch_ns is None:
            self._epoch_ns = self._wall_ns() - (int(round(t * 1e9)) if math.isfinite(t) else 0)
        return self._epoch_ns + int(round(t * 1e9))

    # hot path: once a tick
    def sample(self, t: float) -> bool:
        """Queue what changed since the last call; False if the queue was full (counted)."""
        last = self._last
        changes = []
        for i, s in enumerate(self._signals):
            seq = s.seq
            if seq != last[i]:
                last[i] = seq
                changes.append((i, s.stamp, s.value, seq, s.valid))
        if not changes:
            return True
        return self.recorder.offer(("tick", self.log_ns(t), changes), len(changes))

    def fault(self, plugin: str, doc: dict[str, Any], t: float) -> None:
        self.recorder.offer(("json", fault_key(self.machine, plugin), "fault", self.log_ns(t), encode_json(doc)))

    def close(self, timeout_s: float = 5.0) -> dict[str, Any]:
        return self.recorder.close(timeout_s)
