"""CAN drivers: `can.sensors` (phase READ) and `can.valves` (phase WRITE), on python-can.

The interface and channel come from params: socketcan on the cab computer, virtual in tests,
zenoh (felfw.drivers.zenoh_can) for sim-in-the-loop. The frames, units, counters, checksums and
timeouts are those of the DBC (deploy/can/felfw.dbc, docs/can.md); the checks are
felfw.drivers.can_codec's. Neither plugin raises on a bad frame: it counts it and raises a fault.
"""

from __future__ import annotations

import atexit
import math
from typing import Any

import can
from pydantic import Field, field_validator

from felfw.drivers.calibration import IDENTITY, DelayLine, corrections, delays
from felfw.drivers.zenoh_can import FLAG_ERROR as RAW_FLAG_ERROR
from felfw.drivers.zenoh_can import FLAG_EXTENDED as RAW_FLAG_EXTENDED
from felfw.drivers.zenoh_can import FLAG_REMOTE as RAW_FLAG_REMOTE
from felfw.drivers.can_codec import (
    FAULT_CODES,
    FAULT_RANGE,
    FAULT_TIMEOUT,
    FELFW_NODE,
    CanDatabase,
    CanReceiver,
    CanTransmitter,
)
from felfw.errors import ConfigError
from felfw.plugin import Phase, Plugin, PluginParams
from felfw.ports import In, Out

SI_UNITS = {"theta1": "rad", "theta2": "rad", "p1a": "Pa", "p1b": "Pa", "p2a": "Pa", "p2b": "Pa", "ps": "Pa",
            "ppb": "Pa", "x1": "m", "x2": "m", "joy_boom": "1", "joy_tool": "1", "esl_enable": "bool",
            "rpm": "rpm", "u1": "1", "u2": "1"}
REQUIRED_SENSORS = ["theta1", "theta2", "p1a", "p1b", "p2a", "p2b", "ps", "ppb", "joy_boom", "joy_tool", "esl_enable"]
# A bad frame is discarded and the value ages towards its timeout: a warning. A signal that is
# unusable (timed out, out of range) is an error: its readers must stop using it.
FAULT_SEVERITY = {code: "warning" for code in FAULT_CODES} | {FAULT_TIMEOUT: "error", FAULT_RANGE: "error"}
STATE_FAULTS = frozenset({FAULT_TIMEOUT})  # cleared when the state ends, not after a quiet hold
RAW_ERROR_OR_REMOTE = RAW_FLAG_ERROR | RAW_FLAG_REMOTE  # the flags of a recv_raw frame that carries no data


class CanBusParams(PluginParams):
    interface: str = Field("socketcan", description="python-can interface: socketcan, virtual, zenoh, ...")
    channel: str = Field("can0", description="python-can channel (can0, a virtual channel name, a Zenoh channel)")
    bus_options: dict[str, Any] = Field(default_factory=dict,
                                        description="extra can.Bus kwargs (zenoh: machine, listen, connect, ...)")
    dbc: str | None = Field(None, description="DBC file; default deploy/can/felfw.dbc")

    @field_validator("interface")
    @classmethod
    def _known_interface(cls, v: str) -> str:
        if v not in can.interfaces.VALID_INTERFACES:  # python-can's own list, plugins' entry points included
            raise ValueError(f"unknown python-can interface; expected one of {', '.join(sorted(can.interfaces.VALID_INTERFACES))}")
        return v


def open_bus(p: CanBusParams, who: str, dry_run: bool = False) -> can.BusABC | None:
    """A python-can bus from params, or a one-line ConfigError naming the plugin and the bus;
    None in a dry run (the interface is not touched)."""
    if dry_run:
        return None
    try:
        return can.Bus(interface=p.interface, channel=p.channel, **p.bus_options)
    except Exception as exc:  # python-can raises many types (CanInterfaceNotImplementedError, OSError, ...)
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"plugins.{who}: cannot open CAN bus {p.interface}:{p.channel}: {msg}") from None


def shutdown_bus(bus: can.BusABC | None) -> None:
    """Release a bus at close; never raises."""
    if bus is not None:
        try:
            bus.shutdown()
        except Exception:
            pass


def load_database(p: CanBusParams) -> CanDatabase:
    return CanDatabase(p.dbc)


class FaultHold:
    """Event faults (a bad frame) stay raised while they recur and clear after `hold_s` without one,
    so a recurrence is published again and a one-off does not stay active forever."""

    def __init__(self, ctx, hold_s: float) -> None:
        self.ctx = ctx
        self.hold_s = hold_s
        self.last: dict[str, float] = {}

    def raise_(self, code: str, message: str, t: float) -> None:
        self.last[code] = t
        self.ctx.fault(code, message, severity=FAULT_SEVERITY.get(code, "error"))

    def clear_now(self, code: str) -> None:
        self.ctx.clear_fault(code)
        self.last.pop(code, None)

    def clear_quiet(self, t: float, keep: frozenset[str] = frozenset()) -> None:
        if not self.last:  # the usual tick: nothing raised
            return
        for code, t_last in list(self.last.items()):
            if code not in keep and t - t_last >= self.hold_s:
                self.ctx.clear_fault(code)
                del self.last[code]


class CanSensors(Plugin):
    """Decodes the sensor frames into signals. Only a value that passed every check and is within
    its timeout is valid; a timed-out or out-of-range value is invalidated, never fed on as fresh.
    The machine's calibration layer is applied (felfw.drivers.calibration): gain x raw + offset
    for the angles, extensions (eq. 6.1) and pressures, then each channel's alignment delay."""

    class Params(CanBusParams):
        signals: list[str] = Field(default_factory=lambda: list(REQUIRED_SENSORS),
                                   description="DBC signals to publish; add x1, x2, rpm where fitted")
        apply_calibration: bool = Field(True, description="apply the calibration section (gains, offsets, delays)")
        ignore_ids: list[int] = Field(default_factory=list, description="frame ids of other devices on the bus (not faults)")
        max_frames_per_tick: int = Field(2000, ge=1, description="bound on the frames drained in one tick")
        fault_hold_s: float = Field(1.0, gt=0, description="a frame fault clears after this long without a recurrence [s]")

        @field_validator("signals")
        @classmethod
        def _known(cls, v: list[str]) -> list[str]:
            bad = [s for s in v if s not in SI_UNITS or s in ("u1", "u2")]
            if bad or len(set(v)) != len(v) or not v:
                raise ValueError(f"expected distinct sensor signals of the DBC ({', '.join(SI_UNITS)}); got {v}")
            return v

    phase = Phase.READ

    def ports(self):
        return {name: Out(SI_UNITS[name], description="from CAN (deploy/can/felfw.dbc)") for name in self.params.signals}

    def configure(self):
        p = self.params
        self.db = load_database(p)
        known = set(self.db.signal_names(self.db.frames_for(FELFW_NODE)))
        missing = [s for s in p.signals if s not in known]
        if missing:
            raise ConfigError(f"plugins.{self.name}.params.signals: {', '.join(missing)} not received by "
                              f"{FELFW_NODE} in {self.db.path}")
        self.out = {name: self.io[name] for name in p.signals}
        cal = self.ctx.machine.calibration
        self.calib = {name: IDENTITY for name in p.signals}
        self.delay = {}
        if p.apply_calibration:
            self.calib.update(corrections(cal, p.signals))
            self.delay = delays(cal, p.signals)
        self.bus = open_bus(p, self.name, self.ctx.dry_run)
        self._prefetch = getattr(self.bus, "prefetch", None)  # a bus whose frames wait outside it (zenoh_can)
        self._taken = None  # (t, faults) of the frames between_ticks took for the tick at t
        # a poll's frames as (id, flags, data): a bus that gives them without a can.Message (zenoh_can), else
        # from python-can's recv(timeout=0)
        recv_raw = getattr(self.bus, "recv_raw", None)
        self._poll = recv_raw if recv_raw is not None else self._recv_messages
        # the frames decode would only count as `ignored` (the DBC's for other nodes, ignore_ids),
        # dropped where the bus delivers them if it can (zenoh_can.reject_ids): the valves' frame,
        # heard in-process every tick, is then never decoded; the report still counts them
        reject = getattr(self.bus, "reject_ids", None)
        self._rejecting = self.bus if reject is not None else None  # kept past close for the report
        if reject is not None:
            decoded = {f.frame_id for f in self.db.frames_for(FELFW_NODE)}
            reject((set(self.db.by_id) | set(p.ignore_ids)) - decoded)
        self._rejected_at_start = 0
        self.error_frames = 0
        self.max_drained = 0

    def activate(self):
        self.rx = CanReceiver(self.db, FELFW_NODE, start_s=self._now(), ignore_ids=tuple(self.params.ignore_ids),
                              watch=tuple(self.params.signals))
        self.states = [(self.out[name], self.rx.signals[name], *self.calib[name]) for name in self.params.signals
                       if name not in self.delay]
        self.delayed = [(self.out[name], self.rx.signals[name], *self.calib[name], DelayLine(self.delay[name]))
                        for name in self.params.signals if name in self.delay]
        self.faults = FaultHold(self.ctx, self.params.fault_hold_s)
        self._taken = None
        self._rejected_at_start = self._rejected()
        for sig in self.out.values():
            sig.invalidate(self._now())

    def _rejected(self) -> int:
        return self._rejecting.rx_rejected if getattr(self, "_rejecting", None) is not None else 0

    def _now(self) -> float:
        return self.ctx.faults.t

    def between_ticks(self, t):
        """The frames that arrived from other processes while the loop slept, taken into the bus's
        queue and decoded now, for the tick at t that follows (its update raises their faults): the
        tick's poll would end with what the prefetch took (zenoh_can), so the tick sees the same
        values, stamps and faults, without the decode's cost in it. A bus without such a step
        (socketcan's, with its kernel queue) is read in the tick."""
        if self._prefetch is not None:
            self._prefetch()
            self._taken = (t, self._take_frames(t))

    def _recv_messages(self, most: int) -> list[tuple[int, int, bytes]]:
        """recv_raw's frames for a bus without it: up to `most` recv(timeout=0) before the first None."""
        recv, frames = self.bus.recv, []
        while len(frames) < most:
            msg = recv(timeout=0.0)
            if msg is None:
                break
            frames.append((msg.arbitration_id, (RAW_FLAG_ERROR if msg.is_error_frame else 0)
                           | (RAW_FLAG_REMOTE if msg.is_remote_frame else 0)
                           | (RAW_FLAG_EXTENDED if msg.is_extended_id else 0), msg.data))
        return frames

    def _take_frames(self, t) -> list:
        """Poll the bus (at most max_frames_per_tick) and decode what it gives as received at t:
        the frames' faults, in order."""
        rx, found = self.rx, []
        frames = self._poll(self.params.max_frames_per_tick)
        for frame_id, flags, data in frames:
            if flags & RAW_ERROR_OR_REMOTE:
                self.error_frames += bool(flags & RAW_FLAG_ERROR)
                continue
            found += rx.decode(frame_id, data, t, bool(flags & RAW_FLAG_EXTENDED))
        if len(frames) > self.max_drained:
            self.max_drained = len(frames)
        return found

    def update(self, t, dt):
        rx, faults = self.rx, self.faults
        taken, self._taken = self._taken, None
        if taken is not None:
            for f in taken[1]:
                faults.raise_(f.code, f.message, t)
        if taken is None or taken[0] != t:  # no between_ticks before this tick (stepped, an overrun)
            for f in self._take_frames(t):
                faults.raise_(f.code, f.message, t)
        for f in rx.expire(t):
            faults.raise_(f.code, f.message, t)
        for sig, st, gain, offset in self.states:
            if st.fresh:
                if st.stamp != sig.stamp or not sig.valid:
                    sig.set(gain * st.value + offset, st.stamp)
            elif sig.valid:
                sig.invalidate(t)
        for sig, st, gain, offset, line in self.delayed:
            if st.fresh:
                if st.stamp != line.last_stamp:
                    line.push(st.stamp, gain * st.value + offset)
                due = line.release(t)
                if due is not None:
                    sig.set(due[1], due[0])
            else:  # a fault is not delayed: the channel is invalid now, and nothing held comes out later
                line.clear()
                if sig.valid:
                    sig.invalidate(t)
        if FAULT_TIMEOUT in faults.last and not rx.timed_out():
            faults.clear_now(FAULT_TIMEOUT)  # a state, not an event: it ends when every signal is back
        faults.clear_quiet(t, keep=STATE_FAULTS)

    def deactivate(self):
        t = self._now()
        for sig in self.out.values():
            sig.invalidate(t)

    def report(self):
        rep = self.rx.counts.as_dict() if hasattr(self, "rx") else {}
        if "ignored" in rep:  # with those the bus rejected before decoding (configure)
            rep["ignored"] += self._rejected() - self._rejected_at_start
        rep.update(error_frames=getattr(self, "error_frames", 0), max_frames_per_tick=getattr(self, "max_drained", 0),
                   timed_out=sorted(self.rx.timed_out()) if hasattr(self, "rx") else [])
        return rep

    def close(self):
        shutdown_bus(getattr(self, "bus", None))
        self.bus = None


class CanValves(Plugin):
    """Sends u1/u2 as the ValveCommand frame (alive counter, checksum) every tick.

    Normal commands are slew-rate limited (the spool and the load see no steps sharper than
    `max_slew_per_s`); neutral is immediate and is sent when an input is invalid, while any
    error fault is active (`neutral_on_error_faults`), on deactivate, on close and at process exit.
    """

    class Params(CanBusParams):
        frame: str = Field("ValveCommand", description="DBC frame carrying u1, u2")
        max_slew_per_s: float = Field(20.0, gt=0, description="max change of a command, normalised current per second")
        neutral_on_error_faults: bool = Field(True, description="neutral while any plugin has an active error fault")
        send_timeout_s: float = Field(0.002, ge=0, description="python-can send timeout [s]")

    phase = Phase.WRITE
    u1 = In("1")  # fresh while valid: an invalid command sends neutral
    u2 = In("1")

    def configure(self):
        p = self.params
        self.db = load_database(p)
        self.tx = CanTransmitter(self.db, FELFW_NODE)
        spec = self.db.frame(p.frame)
        if {s.name for s in spec.signals} != {"u1", "u2"}:
            raise ConfigError(f"plugins.{self.name}.params.frame: {p.frame} must carry exactly u1 and u2")
        self.bus = open_bus(p, self.name, self.ctx.dry_run)
        # the frame's send: without a can.Message where the bus can (zenoh_can), else python-can's send
        send_data = getattr(self.bus, "send_data", None)
        self._send_frame = send_data if send_data is not None else self._send_message
        self.sent = self.send_errors = self.neutral_ticks = self.limited_ticks = 0
        self.out = [0.0, 0.0]
        self._atexit_registered = False

    def activate(self):
        self.out = [0.0, 0.0]
        if not self._atexit_registered:
            atexit.register(self._neutral_at_exit)
            self._atexit_registered = True
        self._send(0.0, 0.0)

    def _neutral_wanted(self) -> str | None:
        if not (self.u1.fresh and self.u2.fresh):
            return "input invalid"
        if self.params.neutral_on_error_faults:
            for f in self.ctx.faults.active():
                if f.severity == "error" and not (f.plugin == self.name and f.code == "can.tx"):
                    return f"fault {f.code} from {f.plugin}"
        return None

    def update(self, t, dt):
        if self._neutral_wanted() is not None:
            self.out = [0.0, 0.0]
            self.neutral_ticks += 1
        else:
            step = self.params.max_slew_per_s * dt
            limited = False
            for i, u in enumerate((self.u1.value, self.u2.value)):
                target = min(max(u, -1.0), 1.0) if math.isfinite(u) else 0.0
                delta = target - self.out[i]
                if abs(delta) > step:
                    delta = math.copysign(step, delta)
                    limited = True
                self.out[i] += delta
            self.limited_ticks += limited
        if self._send(*self.out):
            self.ctx.clear_fault("can.tx")

    def _send(self, u1: float, u2: float) -> bool:
        if getattr(self, "bus", None) is None:  # a dry run, or closed
            return False
        fid, data = self.tx.encode(self.params.frame, {"u1": u1, "u2": u2}, clamp=True)
        try:
            self._send_frame(fid, data, timeout=self.params.send_timeout_s)
        except Exception as exc:  # can.CanError and the OS errors of a dead interface
            self.send_errors += 1
            self.ctx.fault("can.tx", f"valve command not sent on {self.params.interface}:{self.params.channel}: {exc}")
            return False
        self.sent += 1
        return True

    def _send_message(self, arbitration_id: int, data: bytes, timeout: float) -> None:
        """send_data for a bus without it: the standard data frame as a can.Message."""
        self.bus.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False), timeout=timeout)

    def deactivate(self):
        self.out = [0.0, 0.0]
        self._send(0.0, 0.0)

    def _neutral_at_exit(self) -> None:
        try:
            self._send(0.0, 0.0)
        except Exception:
            pass

    def report(self):
        return {"frames_sent": getattr(self, "sent", 0), "send_errors": getattr(self, "send_errors", 0),
                "neutral_ticks": getattr(self, "neutral_ticks", 0), "slew_limited_ticks": getattr(self, "limited_ticks", 0)}

    def close(self):
        bus = getattr(self, "bus", None)
        if bus is None:
            return
        self._send(0.0, 0.0)
        shutdown_bus(bus)
        self.bus = None
        if getattr(self, "_atexit_registered", False):
            atexit.unregister(self._neutral_at_exit)
            self._atexit_registered = False
