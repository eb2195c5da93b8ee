"""The firmware's side of a remote plant (`felfw sim --lockstep | --realtime`, sim/remote.py):

- `sim.remote` (phase READ) writes the plant's sensor and joystick samples (and, with
  truth: true, the ground truth) as this firmware's signals, exactly as `sim.plant` would
  in-process. Lockstep: it waits for the plant's tick k before tick k goes on. Realtime: it
  takes the newest sample of each sensor.
- `sim.remote_cmd` (phase WRITE) sends the tick's valve commands back in lockstep (in realtime
  the plant reads the firmware's published `cmd/u1`, `cmd/u2`).

A plant that goes silent raises `sim.remote.lost` and the sensors go invalid: the firmware
falls to its safe state as with a dead sensor bus.
"""

from __future__ import annotations

import queue
import time
from typing import Literal

from pydantic import Field

from felfw.bus import keys
from felfw.bus.encoding import decode_json, decode_signal, encode_json, zenoh_encoding
from felfw.bus.session import undeclare_quietly, wait_for
from felfw.errors import ConfigError
from felfw.plugin import Phase, Plugin, PluginParams
from plugins.sim_plant import VALVE_COMMAND, PlantSignals
from sim.session import JOYSTICK, measured_signals, plant_outputs
from sim.sensors import sensor_specs

Mode = Literal["lockstep", "realtime"]


def _session(plugin: Plugin):
    """The firmware's Zenoh session; None in a dry run of a config whose bus is on (a run would have one)."""
    session = getattr(plugin.ctx, "session", None)
    if session is None and not (plugin.ctx.dry_run and plugin.ctx.machine.bus.enabled):
        raise ConfigError(f"plugins.{plugin.name}: {type(plugin).__name__} talks to a remote plant over Zenoh: enable the bus")
    return session


class SimRemote(Plugin):
    class Params(PluginParams):
        mode: Mode = Field("lockstep", description="lockstep: wait for the plant's tick; realtime: newest samples")
        timeout_s: float = Field(10.0, gt=0, le=120, description="lockstep: how long to wait for the plant's tick [s]")
        cylinder_extensions: bool = Field(True, description="the plant has the optional x1, x2 sensors")
        rpm_sensor: bool = Field(True, description="the plant sends engine rpm")
        truth: bool = Field(False, description="also write the plant's ground truth (<name>_true, payload_kg)")

    phase = Phase.READ

    def _measured(self) -> list[str]:
        if not hasattr(self, "specs"):
            self.specs = sensor_specs(self.ctx.machine.section_dict("sensors"))
            self.measured = measured_signals(self.specs, self.params.cylinder_extensions, self.params.rpm_sensor)
        return self.measured

    def ports(self):
        measured = self._measured()
        return plant_outputs(self.specs, measured, truth=self.params.truth,
                             joystick_hz=float(self.ctx.machine.sensors.joystick.rate_hz))

    def configure(self):
        session = _session(self)
        machine = self.ctx.machine.machine.name
        self.writer = PlantSignals(self.io, self._measured(), truth=self.params.truth)
        self._all = [sig for _, sig in self.writer.sensors + self.writer.joystick]
        self.inbox: queue.Queue = queue.Queue()
        self.latest: dict[str, tuple] = {}
        self.undecodable_hw = self.undecodable_truth = 0  # before the subscribers' callbacks can run
        self.truth_latest: dict[str, float] = {}
        if session is None:  # dry run
            pass
        elif self.params.mode == "lockstep":
            self.sub = session.declare_subscriber(keys.tick_key(machine, "plant"),
                                                  lambda s: self.inbox.put(s.payload.to_bytes()))
        else:
            self.sub = session.declare_subscriber(f"{keys.machine_prefix(machine)}/sim/hw/*", self._on_hw)
            if self.params.truth:
                self.truth_sub = session.declare_subscriber(f"{keys.machine_prefix(machine)}/sim/truth/*", self._on_truth)
        self.k = 0
        self.lost = False
        self.seen: dict[str, int] = {}

    def _on_hw(self, sample) -> None:
        try:
            self.latest[str(sample.key_expr).rsplit("/", 1)[-1]] = decode_signal(sample.payload.to_bytes())
        except ValueError:
            self.undecodable_hw += 1  # one counter per callback thread; in report()

    def _on_truth(self, sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        try:
            self.truth_latest[name.removesuffix("_true")] = decode_signal(sample.payload.to_bytes()).value
        except ValueError:
            self.undecodable_truth += 1

    def update(self, t, dt):
        if self.params.mode == "lockstep":
            self._lockstep(t)
        else:
            self._realtime(t)
        self.k += 1

    def _lockstep(self, t: float) -> None:
        deadline = time.monotonic() + (0.0 if self.lost else self.params.timeout_s)
        while True:
            try:
                msg = decode_json(self.inbox.get(timeout=max(0.0, deadline - time.monotonic())))
            except queue.Empty:
                if not self.lost:
                    self.lost = True
                    self.ctx.fault("sim.remote.lost", f"no plant tick {self.k} within {self.params.timeout_s:g} s")
                    for sig in self._all:
                        sig.invalidate(t)
                return
            if msg.get("tick") == self.k:
                break
        if self.lost:
            self.lost = False
            self.ctx.clear_fault("sim.remote.lost")
        hw = msg["hw"]
        readings = {n: (v if ok else None) for n, (v, ok) in hw.items()}
        joystick = {n: readings[n] for n in JOYSTICK} if readings.get(JOYSTICK[0]) is not None else {}
        self.writer.write(t, readings, joystick, msg.get("truth", {}))

    def _realtime(self, t: float) -> None:
        fresh = {}
        for n, s in list(self.latest.items()):
            if self.seen.get(n) != s.seq:
                self.seen[n] = s.seq
                fresh[n] = s.value if s.valid else None
        joystick = {n: fresh[n] for n in JOYSTICK if fresh.get(n) is not None}
        truth = dict(self.truth_latest) if self.params.truth and len(self.truth_latest) == len(self.writer.truth) else {}
        self.writer.write(t, fresh, joystick if len(joystick) == len(JOYSTICK) else {}, truth)

    def report(self):
        """Samples from the remote plant that failed to decode (realtime mode): counted, not lost silently."""
        return {"undecodable_hw": getattr(self, "undecodable_hw", 0), "undecodable_truth": getattr(self, "undecodable_truth", 0)}

    def close(self):
        undeclare_quietly(getattr(self, "sub", None), getattr(self, "truth_sub", None))


class SimRemoteCmd(Plugin):
    class Params(PluginParams):
        mode: Mode = Field("lockstep", description="as the sim.remote plugin's mode")
        timeout_s: float = Field(10.0, gt=0, le=120, description="how long to wait for the plant to subscribe [s]")

    phase = Phase.WRITE
    u1 = VALVE_COMMAND
    u2 = VALVE_COMMAND

    def configure(self):
        import zenoh

        self.pub = None
        session = _session(self) if self.params.mode == "lockstep" else None
        if session is not None:
            self.pub = session.declare_publisher(keys.tick_key(self.ctx.machine.machine.name, "fw"), encoding=zenoh_encoding("tick"),
                                                 congestion_control=zenoh.CongestionControl.BLOCK,
                                                 priority=zenoh.Priority.REAL_TIME, express=True)
        self.k = 0
        self.matched = False

    def update(self, t, dt):
        if self.pub is not None:
            if not self.matched:
                wait_for(lambda: self.pub.matching_status.matching, self.params.timeout_s, 0.002)
                self.matched = True
            self.pub.put(encode_json({"tick": self.k, "cmd": {"u1": self.u1.value, "u2": self.u2.value}}))
        self.k += 1

    def deactivate(self):
        if getattr(self, "pub", None) is not None:
            try:
                self.pub.put(encode_json({"tick": self.k, "stop": True}))
            except Exception:
                pass

    def close(self):
        undeclare_quietly(getattr(self, "pub", None))
