"""The cyclic executive: builds the plugin graph from a config and runs it tick by tick.

Per tick: read phase (drivers) -> update phase (estimators, controllers, safety) -> write
phase (actuators), each phase in data-flow order; then every signal is handed to the bus.
On the wall clock, a plugin's optional `between_ticks(t)` runs in the loop thread just before each
deadline (felfw.clock.WallClock's spin), t the time of the tick that follows: a driver's work that
is ready before the tick (a CAN bus decoding the frames that arrived while the loop slept), timed
apart (`between_ticks_stats`).
On the wall clock the garbage collector runs after a tick, never inside one: automatic collection
is off while the loop runs, and the loop collects the generation CPython's thresholds call for
once the tick is done (timed apart, `gc_stats`), where the loop would otherwise sleep.
A failing plugin is isolated: deactivated, outputs invalidated (commands to neutral in the
same tick), a fault published, its fallback activated; the loop keeps running.
"""

from __future__ import annotations

import gc
import logging
import os
import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable

from felfw.clock import SteppedClock, WallClock
from felfw.config.loader import blame, provenance
from felfw.config.plugins import rate_divider, validate_params
from felfw.config.schema import MachineConfig
from felfw.errors import ConfigError, UserError
from felfw.faults import FaultLog
from felfw.plugin import Phase, Plugin, PluginContext
from felfw.ports import BoundIn, In, Out, Port
from felfw.registry import load_type
from felfw.signals import Signal, SignalTable
from felfw.stats import TimingStats

log = logging.getLogger("felfw.scheduler")


@dataclass
class Slot:
    """One configured plugin instance and its bookkeeping."""

    name: str
    type: str
    plugin: Plugin
    divider: int
    phase: Phase
    enabled: bool
    fallback: str | None
    outputs: list[Signal] = field(default_factory=list)
    ports: dict[str, Port] = field(default_factory=dict)
    inputs: list[BoundIn] = field(default_factory=list)
    sampled: list[BoundIn] = field(default_factory=list)  # the inputs with a writer whose freshness each tick sets
    active: bool = False
    failed: bool = False
    stats: TimingStats = field(default_factory=TimingStats)
    is_fallback_for: str | None = None
    first_tick: int = 0  # a fallback started in tick k updates from k + 1: the failing tick stays neutral
    configured: bool = False  # configure() was called: only then has it anything to close


class ParamRequest:
    """A queued run-time params change; done once the loop applied or refused it (felfw.config.changes)."""

    def __init__(self, plugin: str, params: Any) -> None:
        self.plugin = plugin
        self.params = params
        self.error: str | None = None
        self.done = threading.Event()


class Scheduler:
    def __init__(self, cfg: MachineConfig, options: dict[str, Any] | None = None, *, dry_run: bool = False) -> None:
        self.cfg = cfg
        self.dry_run = dry_run  # plugins configure without I/O (felfw config validate)
        self.options = dict(options or {})
        self.rate_hz = float(cfg.scheduler.rate_hz)
        self.period = 1.0 / self.rate_hz
        self.signals = SignalTable()
        self.faults = FaultLog()
        self.slots: dict[str, Slot] = {}
        self.order: list[Slot] = []
        self.tick = 0
        self.tick_stats = TimingStats()
        self.lateness_stats = TimingStats()
        self.between_ticks_stats = TimingStats()
        self.gc_stats = TimingStats()  # the collections the wall-clock loop made after its ticks
        self._between: list[Slot] = []  # the slots whose plugin has between_ticks(t)
        self.overruns = 0
        self.skipped = 0
        # what start() applied of scheduler.realtime to the loop thread: a report says under
        # which policy its timings were taken (a refused SCHED_FIFO leaves the default policy)
        self.realtime: dict[str, Any] = {}
        self.bus = None  # felfw.bus.session.FirmwareBus, attached by the runtime
        self.after_tick: list[Callable[[int, float], None]] = []
        self._pending_params: list[ParamRequest] = []
        self._stop = False
        self._build()

    # ---------------------------------------------------------------- build
    def _build(self) -> None:
        cfg, prov = self.cfg, provenance(self.cfg)
        fallbacks = {s.fallback: n for n, s in cfg.plugins.items() if s.fallback and s.enabled}
        for name, spec in cfg.plugins.items():
            if not spec.enabled and name not in fallbacks:
                continue
            cls = load_type(spec.type, f"{blame(prov, ('plugins', name, 'type'))}: plugins.{name}.type")
            params = validate_params(cfg, name, spec.params, prov)
            rate = spec.rate_hz if spec.rate_hz is not None else self.rate_hz
            div = rate_divider(self.rate_hz, rate)
            if div is None:  # load_config checks this too; a programmatic config may not have
                raise ConfigError(f"plugins.{name}.rate_hz = {rate:g}: must divide scheduler.rate_hz = {self.rate_hz:g}")
            ctx = PluginContext(name, cfg, self.signals, self.faults, rate, self.options, dry_run=self.dry_run)
            try:
                plugin = cls(params, ctx)
            except UserError:
                raise
            except Exception as exc:
                raise ConfigError(f"plugins.{name}: {spec.type} could not be created: {type(exc).__name__}: {exc}") from None
            self.slots[name] = Slot(name, spec.type, plugin, div, plugin.phase, spec.enabled, spec.fallback,
                                    is_fallback_for=fallbacks.get(name))
        self._declare_outputs()
        self._bind_inputs()
        self.order = self._sort()
        self._between = [s for s in self.order if callable(getattr(s.plugin, "between_ticks", None))]

    def _declare_outputs(self) -> None:
        for slot in self.slots.values():
            slot.ports = dict(slot.plugin.ports())
        for slot in self.slots.values():
            if slot.is_fallback_for:
                continue
            for key, port in slot.ports.items():
                if isinstance(port, Out):
                    sig = self.signals.declare(port.spec(key, slot.plugin.params), slot.name)  # a second writer: ConfigError
                    slot.outputs.append(sig)
                    slot.plugin.io[key] = sig
        for slot in self.slots.values():
            primary = slot.is_fallback_for
            if not primary:
                continue
            allowed = {s.name for s in self.slots[primary].outputs}
            for key, port in slot.ports.items():
                if not isinstance(port, Out):
                    continue
                spec = port.spec(key, slot.plugin.params)
                if spec.name not in allowed:
                    raise ConfigError(
                        f"plugins.{slot.name} is the fallback of plugins.{primary} but writes {spec.name!r}, "
                        f"which {primary} does not"
                    )
                sig = self.signals[spec.name]
                if sig.unit != spec.unit:
                    raise ConfigError(f"plugins.{slot.name} is the fallback of plugins.{primary} but writes {spec.name!r} "
                                      f"in {spec.unit!r}, {primary} in {sig.unit!r}")
                slot.outputs.append(sig)
                slot.plugin.io[key] = sig

    def _bind_inputs(self) -> None:
        """Every In to its writer's signal: a required one without a writer, or a unit other
        than the writer's, is a config error; then the class-attribute ports become attributes."""
        for slot in self.slots.values():
            plugin = slot.plugin
            ins = [(k, p) for k, p in slot.ports.items() if isinstance(p, In)]
            if plugin.reads_every_signal:
                ins += [(n, In(None, required=False, raw=True)) for n in self.signals.names() if n not in slot.ports]
            for key, port in ins:
                bound = BoundIn(key, port, plugin.params, None)
                sig = self.signals.get(bound.name)
                if sig is None and bound.required:
                    raise ConfigError(f"plugins.{slot.name} reads {bound.name!r}, but no plugin writes it")
                if sig is not None and bound.unit is not None and sig.unit != bound.unit:
                    raise ConfigError(f"signal {bound.name!r}: plugins.{sig.writer} writes it in {sig.unit!r}, "
                                      f"plugins.{slot.name} reads it in {bound.unit!r}")
                bound.signal = sig
                plugin.io[key] = bound
                slot.inputs.append(bound)
                if sig is not None and not bound.raw:
                    slot.sampled.append(bound)
            plugin.expose_ports()

    def _sort(self) -> list[Slot]:
        writers: dict[str, list[str]] = {}
        for slot in self.slots.values():
            for sig in slot.outputs:
                writers.setdefault(sig.name, []).append(slot.name)
        order: list[Slot] = []
        for phase in Phase:
            members = [s for s in self.slots.values() if s.phase == phase]
            deps: dict[str, set[str]] = {}
            for s in members:
                deps.setdefault(s.name, set()).update(
                    w for p in s.inputs if p.delay is None for w in writers.get(p.name, ())
                    if w != s.name and self.slots[w].phase == phase
                )
                # a previous-tick read: the writer runs after the reader, so the reader sees
                # the value the writer left last tick (a writer in a later phase does anyway)
                for p in s.inputs:
                    if p.delay != "previous":
                        continue
                    for w in writers.get(p.name, ()):
                        if w != s.name and self.slots[w].phase == phase:
                            deps.setdefault(w, set()).add(s.name)
            done: list[str] = []
            pending = [s.name for s in members]
            while pending:
                ready = [n for n in pending if deps[n] <= set(done)]
                if not ready:
                    cycle = " -> ".join(pending)
                    raise ConfigError(f"plugins form a cycle in the {phase.name.lower()} phase: {cycle}")
                done.append(ready[0])
                pending.remove(ready[0])
            order.extend(self.slots[n] for n in done)
        return order

    # ---------------------------------------------------------------- lifecycle
    def configure_plugins(self) -> None:
        """configure() every plugin in order: a UserError is the config's (raised, one line); any
        other exception fails that plugin. `felfw config validate` runs this alone, dry."""
        for slot in self.order:
            slot.configured = True
            try:
                slot.plugin.configure()
            except UserError:
                raise
            except Exception as exc:
                # its fallback may come later in the order: start it once every plugin is configured
                self._fail(slot, "plugin.configure", exc, start_fallback=False)

    def start(self) -> None:
        self.configure_plugins()
        for slot in self.order:
            if slot.enabled and not slot.failed:
                self._activate(slot)
        for slot in self.order:
            if slot.failed:
                self._start_fallback(slot)
        self._realtime_setup()
        gc.collect()
        gc.freeze()  # start-up garbage is never scanned again: no 100 ms collection pauses

    def _activate(self, slot: Slot) -> None:
        try:
            slot.plugin.activate()
            slot.active = True
        except Exception as exc:
            self._fail(slot, "plugin.activate", exc)

    def _realtime_setup(self) -> None:
        rt = self.cfg.scheduler.realtime
        applied: dict[str, Any] = {"policy": "default", "priority": None, "cpus": None}
        if rt.cpus:
            try:
                os.sched_setaffinity(0, set(rt.cpus))
                applied["cpus"] = sorted(rt.cpus)
            except (OSError, AttributeError) as exc:
                log.warning("CPU affinity %s not applied: %s", rt.cpus, exc)
                applied["cpus_refused"] = str(exc)
        if rt.priority:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt.priority))
                applied["policy"], applied["priority"] = "SCHED_FIFO", rt.priority
            except (OSError, AttributeError) as exc:
                log.warning("SCHED_FIFO priority %d not applied (%s); running with the default policy", rt.priority, exc)
                applied["priority_refused"] = str(exc)
        self.realtime = applied

    def stop(self) -> None:
        """Deactivate everything (actuators neutral) and release resources. Never raises."""
        for slot in reversed(self.order):
            if slot.active:
                try:
                    slot.plugin.deactivate()
                except Exception:
                    log.exception("plugins.%s: deactivate failed", slot.name)
                slot.active = False
        for sig in self.signals:
            if sig.plane == "cmd":
                sig.invalidate(self.tick * self.period)
        for slot in reversed(self.order):
            if not slot.configured:
                continue
            try:
                slot.plugin.close()
            except Exception as exc:  # one line; the traceback with FELFW_DEBUG=1
                log.warning("plugins.%s: close failed: %s: %s", slot.name, type(exc).__name__, exc,
                            exc_info=log.isEnabledFor(logging.DEBUG))
        gc.unfreeze()

    # ---------------------------------------------------------------- faults
    def _fail(self, slot: Slot, code: str, exc: BaseException | None, message: str | None = None,
              start_fallback: bool = True) -> None:
        if message is None:
            where = traceback.extract_tb(exc.__traceback__)[-1] if exc is not None and exc.__traceback__ else None
            at = f" ({os.path.basename(where.filename)}:{where.lineno})" if where else ""
            message = f"{type(exc).__name__}: {exc}{at}"
        t = self.tick * self.period
        slot.failed = True
        if slot.active:
            slot.active = False
            try:
                slot.plugin.deactivate()
            except Exception:
                log.exception("plugins.%s: deactivate after failure failed", slot.name)
        for sig in slot.outputs:
            sig.invalidate(t)  # commands take their safe value now, before the write phase
        self.faults.raise_fault(slot.name, code, message)
        if self.bus is not None:
            self.bus.plugin_down(slot.name)
        if start_fallback:
            self._start_fallback(slot, self.tick + 1)  # from the next tick, wherever it sits in the order

    def _start_fallback(self, slot: Slot, first_tick: int = 0) -> None:
        fb = slot.fallback
        if fb and fb in self.slots and not self.slots[fb].failed and not self.slots[fb].active:
            log.warning("plugins.%s failed; activating fallback plugins.%s", slot.name, fb)
            self.slots[fb].first_tick = first_tick
            self._activate(self.slots[fb])

    # ---------------------------------------------------------------- params at run time
    def request_params(self, plugin: str, params: Any) -> ParamRequest:
        """Queue params already checked (felfw.config.changes.check_change); applied at the start
        of the next tick (thread-safe append)."""
        request = ParamRequest(plugin, params)
        self._pending_params.append(request)
        return request

    def params_of(self, plugin: str) -> Any:
        """The params a plugin runs with from the next tick: the newest change queued for it, else
        those in effect (what `felfw param get` shows, and what the next change starts from)."""
        for request in reversed(list(self._pending_params)):
            if request.plugin == plugin:
                return request.params
        return self.slots[plugin].plugin.params

    def _apply_params(self) -> None:
        while self._pending_params:
            request = self._pending_params.pop(0)
            slot = self.slots.get(request.plugin)
            if slot is not None:
                request.error = self._take_params(slot, request.params)
            request.done.set()

    def _take_params(self, slot: Slot, params: Any) -> str | None:
        """on_params, or on any exception the plugin as it was (its attributes restored) and a
        warning: a params change never kills a plugin. Returns the refusal, or None."""
        plugin = slot.plugin
        before = dict(plugin.__dict__)
        try:
            plugin.on_params(params)
            for port in slot.inputs:  # a port's timeout may be a param
                port.retime(plugin.params)
            return None
        except Exception as exc:
            plugin.__dict__.clear()
            plugin.__dict__.update(before)
            for port in slot.inputs:
                port.retime(plugin.params)  # the old params' timeouts (they were valid)
            why = f"plugins.{slot.name}: params change undone, {type(exc).__name__}: {exc}"
            self.faults.raise_fault(slot.name, "plugin.params", why, severity="warning")
            self.faults.clear_fault(slot.name, "plugin.params")  # an event, not a state: the next one is reported too
            return why

    # ---------------------------------------------------------------- run
    def step(self, k: int) -> None:
        """Run tick k (time k x period)."""
        t = k * self.period
        self.tick = k
        self.faults.tick = k
        self.faults.t = t
        if self._pending_params:
            self._apply_params()
        clock_ns = time.perf_counter_ns
        t0 = clock_ns()
        for slot in self.order:
            if not slot.active or k % slot.divider or k < slot.first_tick:
                continue
            s0 = clock_ns()
            for port in slot.sampled:  # what update() sees (felfw.ports.BoundIn): the hot path, no calls
                sig = port.signal
                timeout = port.timeout
                if sig.valid and (timeout is None or t - sig.stamp <= timeout):
                    port.fresh = True
                    port.value = sig.value
                else:
                    port.fresh = False
                    port.value = port.default
            try:
                ok = slot.plugin.update(t, slot.divider * self.period)
            except Exception as exc:
                slot.stats.add(clock_ns() - s0)
                self._fail(slot, "plugin.exception", exc)
                continue
            slot.stats.add(clock_ns() - s0)
            if ok is False:
                self._fail(slot, "plugin.error", None, "update() returned an error")
        if self.bus is not None:
            self.bus.publish(k, t)
        for fn in self.after_tick:
            fn(k, t)
        self.tick_stats.add(clock_ns() - t0)

    def run(self, n_ticks: int, clock: SteppedClock | WallClock | None = None) -> None:
        """Run ticks 0 .. n_ticks - 1 (a wall clock may skip some)."""
        clock = clock or SteppedClock(self.period)
        idle = self._between_ticks if self._between else None
        own_gc = not isinstance(clock, SteppedClock) and gc.isenabled()  # a stepped run never waits
        if own_gc:
            gc.disable()
        try:
            clock.start()
            k = 0
            while k < n_ticks and not self._stop:
                k2, late = clock.wait_tick(k, idle)
                if k2 != k:
                    self.overruns += 1
                    self.skipped += k2 - k
                    k = k2
                    if k >= n_ticks:
                        break
                self.lateness_stats.add(int(late * 1e9))
                self.step(k)
                if own_gc:
                    self._collect_after_tick()
                k += 1
            self.tick = k
        finally:
            if own_gc:
                gc.enable()

    def _collect_after_tick(self) -> None:
        """The collection CPython would have made by now, if any: the oldest generation whose
        count exceeds its threshold (allocations for 0, younger collections for 1 and 2), as
        gc_collect_generations does, but for a full collection without its rule that the
        long-lived objects grew by 25 % (not visible from Python): more often, over a small heap
        (start() froze the start-up's objects). Every thread's allocations count, so no
        collection lands in a tick of this loop."""
        c0, c1, c2 = gc.get_count()
        t0, t1, t2 = gc.get_threshold()
        if c0 <= t0 or t0 == 0:  # t0 = 0: the process turned collection off
            return
        start = time.perf_counter_ns()
        gc.collect(2 if c2 > t2 else 1 if c1 > t1 else 0)
        self.gc_stats.add(time.perf_counter_ns() - start)

    def _between_ticks(self, k: int) -> None:
        """Every active plugin's between_ticks(t), t the time of tick k, the one the clock waits
        for (it runs this only when k comes next); one that raises fails as in update()."""
        clock_ns = time.perf_counter_ns
        t0 = clock_ns()
        t = k * self.period  # as step(k) computes it: a driver matches what it took by t
        for slot in self._between:
            if slot.active:
                try:
                    slot.plugin.between_ticks(t)
                except Exception as exc:
                    self._fail(slot, "plugin.exception", exc)
        self.between_ticks_stats.add(clock_ns() - t0)

    def request_stop(self) -> None:
        self._stop = True

    # ---------------------------------------------------------------- introspection
    def plugin_stats(self) -> dict[str, dict[str, Any]]:
        out = {}
        for slot in self.order:
            s = slot.stats.summary_us()
            out[slot.name] = {"type": slot.type, "failed": slot.failed,
                              "rate_hz": self.rate_hz / slot.divider,
                              "p50_us": s["p50"], "p99_us": s["p99"], "max_us": s["max"], "calls": s["count"]}
        return out

    def graph(self) -> list[dict[str, Any]]:
        """The plugin graph in run order: each plugin's ports with units, writers, readers,
        timeouts and delays (`felfw config show --graph`)."""
        readers: dict[str, list[str]] = {}
        for slot in self.order:
            for p in slot.inputs:
                if p.signal is not None:
                    readers.setdefault(p.name, []).append(slot.name)
        out = []
        for slot in self.order:
            ins = [{"signal": p.name, "unit": p.unit, "writer": p.signal.writer if p.signal is not None else None,
                    "timeout_s": p.timeout, "delay": p.delay, "required": p.required, "raw": p.raw} for p in slot.inputs]
            outs = [{"signal": s.name, "unit": s.unit, "plane": s.plane, "readers": readers.get(s.name, [])}
                    for s in slot.outputs]
            out.append({"plugin": slot.name, "type": slot.type, "phase": slot.phase.name.lower(),
                        "rate_hz": self.rate_hz / slot.divider, "enabled": slot.enabled,
                        "fallback_for": slot.is_fallback_for, "inputs": ins, "outputs": outs})
        return out

    def catalogue(self) -> list[dict[str, Any]]:
        """The signal catalogue (fel/{machine}/meta): name, unit, plane, writer, rate."""
        dec = self.cfg.bus.decimation
        out = []
        for sig in self.signals:
            slot = self.slots[sig.writer]
            rate = min(sig.rate_hz, self.rate_hz / slot.divider) if sig.rate_hz else self.rate_hz / slot.divider
            out.append({"name": sig.name, "unit": sig.unit, "plane": sig.plane, "writer": sig.writer,
                        "rate_hz": rate / dec.get(sig.name, 1), "description": sig.description})
        return out
