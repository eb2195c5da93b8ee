"""The standalone logger: records ``fel/{machine}/**`` from another process over Zenoh.

Zenoh calls the subscriber callback on its own threads, so the callback only copies the key,
the payload and the receive time into the recorder's queue; decoding, routing and writing
happen on the writer thread. The signal catalogue (``fel/{machine}/meta``) is asked for until
it answers, stored in the log, and gives each signal channel its unit.
"""

from __future__ import annotations

import json
import math
import struct
import threading
import time
from typing import Any, Callable, Sequence

from felfw.bus.encoding import SIGNAL_SIZE
from felfw.bus.keys import chunk, machine_prefix, meta_key
from felfw.errors import UserError
from felfw.logbook.recorder import DEFAULT_CAPACITY, BackgroundRecorder
from felfw.logbook.schemas import Route, route_for_key, signal_message
from felfw.logbook.writer import LogOptions, RotatingLog, check_log_path

_SEQ = struct.Struct("<Q")
_STAMP = struct.Struct("<d")
CATALOGUE_RETRY_S = 2.0
CATALOGUE_TIMEOUT_S = 1.0


def stamp_ns(stamp: float) -> int:
    """A sample stamp (s) as MCAP publish time (ns); 0 when it has none."""
    if not math.isfinite(stamp) or stamp < 0:
        return 0
    return int(round(stamp * 1e9))


class BusSampleHandler:
    """Queue items ``(key, payload, encoding, recv_ns)`` -> log messages."""

    def __init__(self, machine: str) -> None:
        self.machine = machine
        self.units: dict[str, str] = {}
        self.catalogue: dict[str, Any] | None = None
        self._routes: dict[str, Route | None] = {}
        self.malformed = 0
        self.ignored = 0
        self.signals = 0
        self.events = 0

    def counters(self) -> dict[str, int]:
        return {"malformed": self.malformed, "ignored": self.ignored, "signals": self.signals, "events": self.events}

    def handle(self, log: RotatingLog, item: tuple[str, bytes, str, int]) -> None:
        key, payload, encoding, recv_ns = item
        try:
            route = self._routes[key]
        except KeyError:
            route = self._routes[key] = route_for_key(key)
        if route is None:
            if not encoding.startswith("application/json"):
                self.ignored += 1
                return
            route = Route("event")
        if route.kind == "signal":
            if len(payload) != SIGNAL_SIZE:
                self.malformed += 1
                return
            meta = {"name": route.name, "plane": route.plane, "machine": self.machine}
            unit = self.units.get(route.name)
            if unit is not None:
                meta["unit"] = unit
            seq = _SEQ.unpack_from(payload, 16)[0]
            pub = stamp_ns(_STAMP.unpack_from(payload, 0)[0])
            log.add(key, "signal", meta, recv_ns, pub, seq & 0xFFFFFFFF, signal_message(payload))
            self.signals += 1
            return
        try:
            doc = json.loads(payload)
        except (ValueError, UnicodeDecodeError):
            self.malformed += 1
            return
        if not isinstance(doc, dict):
            self.malformed += 1
            return
        if route.kind == "meta":
            self._take_catalogue(doc)
        meta = {"machine": self.machine}
        if route.name:
            meta["source"] = route.name
        log.add(key, route.kind, meta, recv_ns, recv_ns, 0, payload)
        self.events += 1

    def _take_catalogue(self, doc: dict[str, Any]) -> None:
        self.catalogue = doc
        for entry in doc.get("signals", []):
            if isinstance(entry, dict) and isinstance(entry.get("name"), str) and isinstance(entry.get("unit"), str):
                self.units[entry["name"]] = entry["unit"]


def zenoh_config(connect: Sequence[str] = (), listen: Sequence[str] = (), mode: str = "peer",
                 multicast_scouting: bool = False, config_file: str | None = None):
    """A zenoh.Config for the logger's own session."""
    import zenoh

    if config_file:
        try:
            conf = zenoh.Config.from_file(config_file)
        except Exception as exc:  # zenoh raises its own error type for a bad file
            raise UserError(f"{config_file}: not a valid Zenoh config: {exc}") from None
    else:
        conf = zenoh.Config()
    if mode not in ("peer", "client"):
        raise UserError(f"zenoh mode {mode!r}: expected peer or client")
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "true" if multicast_scouting else "false")
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    return conf


class BusRecorder:
    """Record one machine's bus to an MCAP file (or a rotating series) until closed.

    Use as a context manager, or call :meth:`start` then :meth:`close` (always: an open Zenoh
    session with a subscriber keeps the process from exiting).
    """

    def __init__(
        self,
        out: str,
        machine: str,
        zconf: Any,
        options: LogOptions | None = None,
        capacity: int = DEFAULT_CAPACITY,
        wall_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        chunk(machine, "machine name")
        self.out = str(check_log_path(out))
        self.machine = machine
        self._zconf = zconf
        self.options = options or LogOptions()
        self.handler = BusSampleHandler(machine)
        meta = {"machine": machine, "source": "bus", "subscription": f"{machine_prefix(machine)}/**"}
        self.recorder = BackgroundRecorder(
            lambda: RotatingLog(self.out, self.options, meta), self.handler, capacity=capacity, wall_ns=wall_ns
        )
        self._wall_ns = wall_ns
        self._session = None
        self._subscriber = None
        self._catalogue_thread: threading.Thread | None = None
        self._closing = threading.Event()

    def start(self) -> "BusRecorder":
        import zenoh

        self.recorder.start()
        try:
            self._session = zenoh.open(self._zconf)
            offer, wall_ns = self.recorder.offer, self._wall_ns

            def on_sample(sample) -> None:  # on a Zenoh thread: copy and enqueue, nothing else
                offer((str(sample.key_expr), sample.payload.to_bytes(), str(sample.encoding), wall_ns()))

            self._subscriber = self._session.declare_subscriber(f"{machine_prefix(self.machine)}/**", on_sample)
        except Exception:
            self.close()
            raise
        self._catalogue_thread = threading.Thread(target=self._ask_catalogue, name="felfw-logger-meta", daemon=True)
        self._catalogue_thread.start()
        return self

    def _ask_catalogue(self) -> None:
        key = meta_key(self.machine)
        while not self._closing.is_set():
            try:
                for reply in self._session.get(key, timeout=CATALOGUE_TIMEOUT_S):
                    if reply.ok is not None:
                        self.recorder.offer((key, reply.ok.payload.to_bytes(), str(reply.ok.encoding), self._wall_ns()))
                        return
            except Exception:  # session closing under us, or no route yet: ask again later
                pass
            self._closing.wait(CATALOGUE_RETRY_S)

    def wait(self, duration_s: float | None, stop: threading.Event | None = None) -> None:
        """Record for ``duration_s`` (None: until ``stop`` is set)."""
        stop = stop or threading.Event()
        if duration_s is None:
            while not stop.wait(0.5):
                pass
        else:
            stop.wait(duration_s)

    def close(self, timeout_s: float = 10.0) -> dict[str, Any]:
        """Stop receiving, write what is queued, finish the file; returns the logger status."""
        self._closing.set()
        try:
            if self._subscriber is not None:
                self._subscriber.undeclare()
                self._subscriber = None
        finally:
            if self._session is not None:
                self._session.close()
                self._session = None
        if self._catalogue_thread is not None:
            self._catalogue_thread.join(CATALOGUE_TIMEOUT_S + 1.0)
        return self.recorder.close(timeout_s)

    def __enter__(self) -> "BusRecorder":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.close()
