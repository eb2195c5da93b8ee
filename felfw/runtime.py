"""Build a scheduler from a config, attach the bus, run it on a clock, report what happened."""

from __future__ import annotations

import logging
import math
import signal
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

import numpy as np

from felfw.clock import SteppedClock, WallClock
from felfw.config.schema import MachineConfig
from felfw.errors import UserError
from felfw.scheduler import Scheduler

log = logging.getLogger("felfw.runtime")


@dataclass
class RunResult:
    t: np.ndarray
    trace: dict[str, np.ndarray]
    report: dict[str, Any]
    faults: list[dict[str, Any]] = field(default_factory=list)


class TraceRecorder:
    """Copies chosen signals into preallocated arrays after every tick (for tests, plots, demo)."""

    def __init__(self, sched: Scheduler, names: Iterable[str], n_ticks: int) -> None:
        names = list(names)
        if names == ["*"]:
            names = sched.signals.names()
        missing = [n for n in names if n not in sched.signals]
        if missing:
            raise UserError(f"cannot record {', '.join(missing)}: no plugin writes it; "
                            f"signals: {', '.join(sched.signals.names())}")
        self.names = names
        self._sigs = [sched.signals[n] for n in names]
        self.t = np.full(n_ticks, np.nan)
        self.data = np.full((len(names), n_ticks), np.nan)
        self.valid = np.zeros((len(names), n_ticks), dtype=bool)
        self.n = 0

    def __call__(self, k: int, t: float) -> None:
        i = self.n
        if i >= self.t.size:
            return
        self.t[i] = t
        for j, sig in enumerate(self._sigs):
            self.data[j, i] = sig.value
            self.valid[j, i] = sig.valid
        self.n = i + 1

    def result(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        n = self.n
        return self.t[:n].copy(), {name: self.data[j, :n].copy() for j, name in enumerate(self.names)}


def _install_stop_handlers(sched: Scheduler, on_sigint: Callable[[], None] | None = None) -> Callable[[], None]:
    """SIGTERM (systemd stop) ends the loop cleanly so the valves go neutral; with on_sigint,
    Ctrl-C does too (a second Ctrl-C raises KeyboardInterrupt as usual)."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = {signal.SIGTERM: signal.getsignal(signal.SIGTERM)}
    signal.signal(signal.SIGTERM, lambda *_: sched.request_stop())
    if on_sigint is not None:
        previous[signal.SIGINT] = signal.getsignal(signal.SIGINT)

        def interrupt(*_) -> None:
            signal.signal(signal.SIGINT, signal.default_int_handler)
            on_sigint()
            sched.request_stop()

        signal.signal(signal.SIGINT, interrupt)

    def restore() -> None:
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    return restore


def run(
    cfg: MachineConfig,
    duration_s: float,
    *,
    realtime: bool = False,
    bus: bool | None = None,
    options: dict[str, Any] | None = None,
    record: Iterable[str] = (),
    progress: Callable[[float, float], None] | None = None,
    on_started: Callable[[Scheduler], None] | None = None,
    stop_on_sigint: bool = False,
    clock: SteppedClock | WallClock | None = None,
) -> RunResult:
    """Run cfg for duration_s of (simulated or wall) time and return traces and the report.
    stop_on_sigint: Ctrl-C ends the loop like SIGTERM and the report says "interrupted": true.
    clock: what paces the ticks instead of the wall or stepped clock realtime picks (a bench's)."""
    if not duration_s > 0:
        raise UserError(f"duration {duration_s!r} s: expected a positive number of seconds")
    sched = Scheduler(cfg, options)
    forever = math.isinf(duration_s)
    if forever and record:
        raise UserError("recording traces needs a finite duration")
    n_ticks = 2**62 if forever else int(round(duration_s * sched.rate_hz))
    recorder = TraceRecorder(sched, record, n_ticks) if record else None
    if recorder:
        sched.after_tick.append(recorder)
    if progress is not None and not forever:
        every = max(1, n_ticks // 200)
        sched.after_tick.append(lambda k, t: progress(t, duration_s) if k % every == 0 else None)
    use_bus = cfg.bus.enabled if bus is None else bus
    session = fw_bus = None
    restore = lambda: None  # noqa: E731
    interrupted: list[bool] = []
    wall0 = time.perf_counter()
    try:
        if use_bus:
            from felfw.bus.session import FirmwareBus, make_config, open_session

            b = cfg.bus
            session = open_session(make_config(b.mode, b.listen, b.connect, b.scouting_multicast, b.config_file))
            fw_bus = FirmwareBus(session, sched)
            for slot in sched.slots.values():
                slot.plugin.ctx.session = session
        sched.start()
        if on_started is not None:
            on_started(sched)
        restore = _install_stop_handlers(sched, (lambda: interrupted.append(True)) if stop_on_sigint else None)
        if clock is None:
            clock = WallClock(sched.period) if realtime else SteppedClock(sched.period)
        wall0 = time.perf_counter()
        sched.run(n_ticks, clock)
    finally:
        wall = time.perf_counter() - wall0
        restore()
        sched.stop()
        if fw_bus is not None:
            try:
                fw_bus.publish(sched.tick, sched.tick * sched.period)  # commands' final neutral values
            except Exception:
                pass
            fw_bus.close()
        if session is not None:
            session.close()
    t, trace = recorder.result() if recorder else (np.zeros(0), {})
    report = make_report(cfg, sched, wall, realtime)
    report["interrupted"] = bool(interrupted)
    return RunResult(t, trace, report, report["faults"])


def bus_off(cfg: MachineConfig) -> MachineConfig:
    """cfg with the bus off (`--no-bus`): what a dry start-up judges session-needing plugins by."""
    if not cfg.bus.enabled:
        return cfg
    return cfg.model_copy(update={"bus": cfg.bus.model_copy(update={"enabled": False})})


def dry_start(cfg: MachineConfig, *, bus: bool | None = None, options: dict[str, Any] | None = None) -> Scheduler:
    """run()'s start-up without I/O (`felfw config validate`): build the scheduler, read the Zenoh
    config the bus would use, configure every plugin dry, in run()'s order, so the same config
    raises the same one line. Plugins that failed are left marked (sched.slots[n].failed), as a
    run would report them. The caller closes with sched.stop()."""
    use_bus = cfg.bus.enabled if bus is None else bus
    if not use_bus:
        cfg = bus_off(cfg)
    sched = Scheduler(cfg, options, dry_run=True)
    try:
        if use_bus:
            from felfw.bus.session import check_decimation, make_config

            b = cfg.bus
            make_config(b.mode, b.listen, b.connect, b.scouting_multicast, b.config_file)
            check_decimation(sched)
        sched.configure_plugins()
    except BaseException:
        sched.stop()
        raise
    return sched


def run_stepped(cfg: MachineConfig, duration_s: float, options: dict[str, Any] | None = None,
                record: Iterable[str] = ()) -> RunResult:
    """Deterministic, as fast as the CPU allows, no bus: for tests and offline campaigns."""
    return run(cfg, duration_s, realtime=False, bus=False, options=options, record=record)


def make_report(cfg: MachineConfig, sched: Scheduler, wall_s: float, realtime: bool) -> dict[str, Any]:
    ticks = sched.tick_stats.count
    sim_s = ticks * sched.period
    report: dict[str, Any] = {
        "machine": cfg.machine.name,
        "loader": cfg.loader.model,
        "implement": cfg.implement.name,
        "clock": "wall" if realtime else "stepped",
        "rate_hz": sched.rate_hz,
        "wall_s": round(wall_s, 4),
        "sim_s": round(sim_s, 6),
        "realtime_factor": round(sim_s / wall_s, 2) if wall_s > 0 else None,
        "ticks": ticks,
        "overruns": sched.overruns,
        "skipped_ticks": sched.skipped,
        "tick_us": {k: v for k, v in sched.tick_stats.summary_us().items() if k != "count"},
        "lateness_us": {k: v for k, v in sched.lateness_stats.summary_us().items() if k != "count"},
        "plugins": sched.plugin_stats(),
        "faults": sched.faults.raised(),
    }
    if realtime:  # the loop thread's policy its timings were taken under
        report["realtime"] = sched.realtime
    if sched.between_ticks_stats.count:  # only a wall-clock run waits: a stepped run's report is as it was
        report["between_ticks_us"] = sched.between_ticks_stats.summary_us()
    if sched.gc_stats.count:  # ... and only it collects after its ticks
        report["gc_after_tick_us"] = sched.gc_stats.summary_us()
    for slot in sched.order:
        try:
            extra = slot.plugin.report()
        except Exception as exc:
            log.warning("plugins.%s: report() failed: %s", slot.name, exc)
            continue
        if extra:
            report[slot.name] = extra
    return report
