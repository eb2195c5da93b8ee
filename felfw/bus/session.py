"""Zenoh sessions for the firmware and for tools.

The embedded default is one peer on loopback with multicast scouting off. Sessions are always
closed (a process with a callback subscriber or queryable hangs at exit otherwise) and nothing
forks after a session is open.
"""

from __future__ import annotations

import json
import logging
import socket
import threading
import time
from collections import deque
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

from felfw.bus import keys
from felfw.bus.encoding import SIGNAL_STRUCT, encode_json, zenoh_encoding
from felfw.clock import HANDOVER_POLL_S
from felfw.errors import ConfigError, UserError

log = logging.getLogger("felfw.bus")

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
TX_QUEUE_BATCHES = 16
# Ticks of samples the put thread may fall behind before the loop waits for it (counted): a
# stepped run outpaces it, a starved one lags. Waiting keeps every sample and their order, as
# putting in the loop did; memory stays bounded.
MAX_PUT_BACKLOG_TICKS = 50
BACKLOG_POLL_S = 0.0002
PUT_THREAD_JOIN_S = 2.0
PARAM_APPLY_S = 0.2  # a param set waits this long for the loop to take the change (20 ticks at 100 Hz); not
# longer: a Zenoh thread waits here, and a lockstep loop waits on Zenoh threads


def free_port() -> int:
    """A TCP port on loopback that nothing listens on now (tests, benchmarks, a second firmware)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def undeclare_quietly(*entities) -> None:
    """Undeclare Zenoh publishers, subscribers, queryables and tokens at close, skipping None:
    at close nothing may raise (the session may be gone already, and the valves' neutral and the
    other entities' undeclaring must still run)."""
    for entity in entities:
        if entity is None:
            continue
        try:
            entity.undeclare()
        except Exception:
            pass


def wait_for(pred, timeout: float = 10.0, step: float = 0.02) -> bool:
    """Poll pred() until it is true or timeout (s) passes: for discovery and matching, where the
    deadline only bounds a hang."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(step)
    return bool(pred())


def make_config(mode: str = "peer", listen: list[str] | None = None, connect: list[str] | None = None,
                scouting_multicast: bool = False, config_file: str | None = None):
    import zenoh

    if config_file:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"{config_file}: Zenoh config file not found")
        try:
            return zenoh.Config.from_file(str(path))
        except Exception as exc:
            raise ConfigError(f"{config_file}: not a valid Zenoh config: {exc}") from None
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("listen/endpoints", json.dumps(list(listen or [])))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect or [])))
    conf.insert_json5("scouting/multicast/enabled", "true" if scouting_multicast else "false")
    # Zenoh's default of 2 batches in the transmit queue drops samples on the DROP plane under a
    # 1 kHz burst of ~30 signals; 16 batches made a 60 s logger run lossless (docs/logging.md)
    conf.insert_json5("transport/link/tx/queue/size/data", str(TX_QUEUE_BATCHES))
    return conf


def open_session(conf):
    import zenoh

    try:
        return zenoh.open(conf)
    except Exception as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if "Address already in use" in msg or "AddrInUse" in msg:
            raise UserError(f"bus: cannot listen ({msg}); is another felfw already running? "
                            "Set bus.listen to a free endpoint") from None
        if "address" in msg.lower():  # e.g. os error 99: no interface of this host has that address
            raise UserError(f"bus: cannot listen ({msg}); listen on an address of this host, "
                            "e.g. tcp/127.0.0.1:7447") from None
        raise UserError(f"bus: cannot open a Zenoh session: {msg}") from None


@contextmanager
def tool_session(connect: str | None = None, mode: str = "peer", config_file: str | None = None) -> Iterator[Any]:
    """A short-lived session for CLI tools: connects to the firmware's endpoint, listens nowhere;
    or, with config_file, whatever that Zenoh config says (a router login)."""
    conf = make_config(mode=mode, listen=[], connect=[connect or DEFAULT_ENDPOINT], config_file=config_file)
    session = open_session(conf)
    try:
        yield session
    finally:
        session.close()


class MatchFlag:
    """`matched` is True while a subscriber (in this process or another) matches the publisher,
    kept up to date by Zenoh's matching listener (callback on Zenoh's thread)."""

    __slots__ = ("matched", "listener")

    def __init__(self, publisher) -> None:
        import zenoh

        self.matched = False
        self.listener = publisher.declare_matching_listener(zenoh.handlers.Callback(self._on_status, indirect=False))
        # read after declaring, so no change can fall between; a match reported meanwhile stands
        # (publishing to nobody for a moment is harmless, missing a subscriber would not be)
        self.matched = self.matched or publisher.matching_status.matching

    def _on_status(self, status) -> None:
        self.matched = status.matching

    def close(self) -> None:
        undeclare_quietly(self.listener)


class Publication(MatchFlag):
    """One signal's publisher and what the hot path needs of it."""

    __slots__ = ("sig", "put", "every", "count", "last_seq")

    def __init__(self, sig, publisher, every: int) -> None:
        self.sig = sig
        self.put = publisher.put
        self.every = every  # bus.decimation: publish every n-th change
        self.count = 0
        self.last_seq = -1
        super().__init__(publisher)


def check_decimation(scheduler) -> dict[str, int]:
    """bus.decimation names only signals the plugins write (checked at start and by validate)."""
    dec = scheduler.cfg.bus.decimation
    unknown = sorted(set(dec) - set(scheduler.signals.names()))
    if unknown:
        raise ConfigError(f"bus.decimation names unknown signals: {', '.join(unknown)}")
    return dec


class FirmwareBus:
    """Publishes the scheduler's signals, faults and statistics; serves params and the catalogue.

    The loop thread packs each tick's changed signals and hands them over as one batch; a put
    thread makes the Zenoh puts (~2-4 us each on the data plane, ~15 us on the express command
    plane, x ~50 signals: most of the core's share of the tick before), taking the batches every
    HANDOVER_POLL_S (felfw.clock). The samples keep their order; close() puts what is queued before
    it returns. The lockstep exchange does not depend on this: its commands travel in its own tick
    messages (plugins/sim_remote.py)."""

    def __init__(self, session, scheduler, put_thread: bool = True) -> None:
        """put_thread=False puts in the loop thread, as before the put thread (for the benchmark's comparison)."""
        import zenoh

        self.session = session
        self.sched = scheduler
        self.machine = scheduler.cfg.machine.name
        m = self.machine
        dec = check_decimation(scheduler)
        self._entries: list[Publication] = []
        sig_enc = zenoh_encoding("signal")
        for sig in scheduler.signals:
            if sig.plane == "cmd":
                pub = session.declare_publisher(keys.signal_key(m, sig.plane, sig.name), encoding=sig_enc,
                                                congestion_control=zenoh.CongestionControl.BLOCK,
                                                priority=zenoh.Priority.REAL_TIME, express=True)
            else:
                pub = session.declare_publisher(keys.signal_key(m, sig.plane, sig.name), encoding=sig_enc,
                                                congestion_control=zenoh.CongestionControl.DROP,
                                                priority=zenoh.Priority.DATA)
            self._entries.append(Publication(sig, pub, dec.get(sig.name, 1)))
        self._fault_enc = zenoh_encoding("fault")
        self._stat_enc = zenoh_encoding("stat")
        self._fault_pubs: dict[str, Any] = {}
        for name in scheduler.slots:
            self._fault_pubs[name] = session.declare_publisher(
                keys.fault_key(m, name), encoding=self._fault_enc,
                congestion_control=zenoh.CongestionControl.BLOCK, priority=zenoh.Priority.INTERACTIVE_HIGH,
                express=True)
        self._stat_pub = session.declare_publisher(keys.stat_key(m, "scheduler"), encoding=self._stat_enc,
                                                   congestion_control=zenoh.CongestionControl.DROP)
        self._plugin_stat_pubs = {name: session.declare_publisher(keys.stat_key(m, name), encoding=self._stat_enc,
                                                                  congestion_control=zenoh.CongestionControl.DROP)
                                  for name in scheduler.slots if name != "scheduler"}
        self._stats_heard = [MatchFlag(p) for p in (self._stat_pub, *self._plugin_stat_pubs.values())]
        self._stats_every = max(1, round(scheduler.cfg.scheduler.stats_period_s * scheduler.rate_hz))
        self._outbox: deque = deque()  # appended by the loop, taken by the put thread (both atomic)
        self._closing = False  # close() was called: the put thread ends once the outbox is empty
        self.queued_ticks = 0  # batches handed over (loop thread)
        self.put_ticks = 0  # batches put (put thread)
        self.backlog_waits = 0  # times the loop waited for the put thread (MAX_PUT_BACKLOG_TICKS behind)
        self.put_errors = 0
        self._putter = threading.Thread(target=self._put_batches, name="felfw-bus-put", daemon=True)
        # whether the put thread takes the batches: read every tick, so not Thread.is_alive() (four
        # Python calls and a lock); the thread clears it when it ends
        self._putting = put_thread
        if put_thread:
            self._putter.start()
        self._lock = threading.Lock()
        self._param_q = session.declare_queryable(f"{keys.machine_prefix(m)}/param/*", self._on_param_query)
        self._meta_q = session.declare_queryable(keys.meta_key(m), self._on_meta_query)
        self._tokens: dict[str, Any] = {}
        for name, slot in scheduler.slots.items():
            if slot.enabled:
                self._tokens[name] = session.liveliness().declare_token(keys.alive_key(m, name))
        scheduler.faults.listeners.append(self._on_fault)
        scheduler.bus = self

    # hot path: once per tick. A signal nobody subscribes to is not put at all (Zenoh would drop
    # it); a changed one is packed straight into its 25 bytes here, in the loop thread, so the
    # put thread sends the tick's values even if it runs later.
    def publish(self, k: int, t: float) -> None:
        pack = SIGNAL_STRUCT.pack
        batch = []
        for e in self._entries:
            sig = e.sig
            seq = sig.seq
            if seq == e.last_seq:
                continue
            e.last_seq = seq
            if e.every > 1:
                e.count += 1
                if e.count % e.every:
                    continue
            if e.matched:
                batch.append((e.put, pack(sig.stamp, sig.value, seq, sig.valid)))
        if batch and not self._putting:  # no put thread (or it ended): put here
            for put, payload in batch:
                put(payload)
        elif batch:
            if self.queued_ticks - self.put_ticks >= MAX_PUT_BACKLOG_TICKS:
                self._wait_for_puts()
            self.queued_ticks += 1
            self._outbox.append(batch)
        if k % self._stats_every == 0 and k and any(f.matched for f in self._stats_heard):
            self.publish_stats(k, t)

    def _wait_for_puts(self) -> None:
        """Until the put thread is half-way through its backlog (sleeping lets it have the GIL)."""
        self.backlog_waits += 1
        while self.queued_ticks - self.put_ticks > MAX_PUT_BACKLOG_TICKS // 2 and self._putting:
            time.sleep(BACKLOG_POLL_S)

    def _put_batches(self) -> None:
        """The put thread: every batch in order, until close() and the outbox is empty."""
        outbox = self._outbox
        try:
            while True:
                if not outbox:
                    if self._closing:
                        if not outbox:  # closing was set after the last append: nothing can follow
                            break
                        continue
                    time.sleep(HANDOVER_POLL_S)
                    continue
                batch = outbox.popleft()
                for put, payload in batch:
                    try:
                        put(payload)
                    except Exception as exc:  # a closed session at shutdown, a transport error: counted, never fatal
                        if not self.put_errors:
                            log.warning("bus: put failed: %s", exc)
                        self.put_errors += 1
                self.put_ticks += 1
        finally:
            self._putting = False

    def publish_stats(self, k: int, t: float) -> None:
        s = self.sched
        self._stat_pub.put(encode_json({
            "tick": k, "t": t, "overruns": s.overruns, "skipped": s.skipped,
            "tick_us": s.tick_stats.summary_us(), "lateness_us": s.lateness_stats.summary_us(),
            "bus": self.put_report()}))
        for name, st in s.plugin_stats().items():
            pub = self._plugin_stat_pubs.get(name)
            if pub is not None:
                pub.put(encode_json({"tick": k, "t": t, **st}))

    def _on_fault(self, fault) -> None:
        pub = self._fault_pubs.get(fault.plugin)
        if pub is None:
            pub = self.session.declare_publisher(keys.fault_key(self.machine, fault.plugin), encoding=self._fault_enc)
            self._fault_pubs[fault.plugin] = pub
        pub.put(encode_json(fault.to_json()))

    def plugin_down(self, name: str) -> None:
        token = self._tokens.pop(name, None)
        if token is not None:
            try:
                token.undeclare()
            except Exception:
                log.exception("liveliness token of %s", name)

    # queryables (Zenoh threads): check here as start-up checks, apply in the scheduler between ticks
    def _on_param_query(self, query) -> None:
        from felfw.config.changes import check_change  # here: tools import this module and need no pydantic
        from felfw.errors import UserError

        name = str(query.key_expr).rsplit("/", 1)[-1]
        slot = self.sched.slots.get(name)
        if slot is None:
            query.reply_err(encode_json({"error": f"no plugin named {name!r}; plugins: {', '.join(self.sched.slots)}"}),
                            encoding=zenoh_encoding("param"))
            return
        try:
            request = json.loads(query.payload.to_bytes()) if query.payload is not None else {}
        except (ValueError, UnicodeDecodeError):
            query.reply_err(encode_json({"error": "request is not JSON"}), encoding=zenoh_encoding("param"))
            return
        changes = request.get("set") if isinstance(request, dict) else None
        with self._lock:
            if changes:
                if not isinstance(changes, dict):
                    query.reply_err(encode_json({"error": "'set' must be an object of key: value"}),
                                    encoding=zenoh_encoding("param"))
                    return
                try:
                    new = check_change(self.sched, name, changes)
                except UserError as exc:
                    query.reply_err(encode_json({"error": str(exc)}), encoding=zenoh_encoding("param"))
                    return
                except Exception as exc:  # never a dead queryable: the change is refused with the reason
                    query.reply_err(encode_json({"error": f"plugins.{name}: {type(exc).__name__}: {exc}"}),
                                    encoding=zenoh_encoding("param"))
                    return
                taken = self.sched.request_params(name, new)
                if taken.done.wait(PARAM_APPLY_S) and taken.error:  # on_params raised: undone by the scheduler
                    query.reply_err(encode_json({"error": taken.error}), encoding=zenoh_encoding("param"))
                    return
            current = self.sched.params_of(name)  # in effect, or queued for the next tick on a stalled loop
        query.reply(query.key_expr, encode_json({"plugin": name, "type": slot.type, "params": current.model_dump(mode="json")}),
                    encoding=zenoh_encoding("param"))

    def _on_meta_query(self, query) -> None:
        s = self.sched
        query.reply(query.key_expr, encode_json({
            "machine": self.machine, "loader": s.cfg.loader.model, "implement": s.cfg.implement.name,
            "rate_hz": s.rate_hz, "signals": s.catalogue(),
            "plugins": {n: {"type": sl.type, "rate_hz": s.rate_hz / sl.divider} for n, sl in s.slots.items()}}),
            encoding=zenoh_encoding("meta"))

    def put_report(self) -> dict[str, int]:
        return {"queued_ticks": self.queued_ticks, "put_ticks": self.put_ticks,
                "backlog_waits": self.backlog_waits, "put_errors": self.put_errors}

    def close(self) -> None:
        self._closing = True  # after every batch queued so far: they are put first
        if self._putter.is_alive():
            self._putter.join(PUT_THREAD_JOIN_S)
        for flag in self._entries + self._stats_heard:
            flag.close()
        undeclare_quietly(*self._tokens.values())
        self._tokens.clear()
        undeclare_quietly(self._param_q, self._meta_q)
