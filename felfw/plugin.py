"""The plugin contract.

A plugin is a thin wrapper around pure math (felfw.model, felfw.control, felfw.estimation):
it declares the signals it reads and writes as ports (felfw.ports: In and Out class
attributes), validates its parameters with a pydantic model, and follows the lifecycle
configure -> activate -> update(t, dt)* -> deactivate. docs/architecture.md has the contract.

update() returning False, or raising, is an error: the scheduler deactivates the plugin,
invalidates its outputs (commands go to their safe value in the same tick), publishes a
fault and activates the configured fallback.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Mapping

from pydantic import BaseModel, ConfigDict

from felfw.ports import BoundIn, Port, class_ports
from felfw.signals import Signal, SignalTable

if TYPE_CHECKING:  # pragma: no cover
    from felfw.config.schema import MachineConfig
    from felfw.faults import FaultLog


class Phase(enum.IntEnum):
    """Phases of one tick. A plugin that reads a signal written in a later phase sees the
    previous tick's value: the phase boundary is the only allowed unit delay."""

    READ = 0  # drivers: sensors in
    UPDATE = 1  # estimators, controllers, safety
    WRITE = 2  # actuators: commands out


class PluginParams(BaseModel):
    """Base of every plugin's params model: unknown keys are errors; units go in the field
    descriptions and, where there is one, in the name's suffix (_s, _hz, _deg, _Pa)."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


@dataclass
class PluginContext:
    """What the core hands a plugin."""

    name: str
    machine: "MachineConfig"
    signals: SignalTable
    faults: "FaultLog"
    rate_hz: float
    options: dict[str, Any] = field(default_factory=dict)  # run-level options (seed, scenario, ...)
    session: Any = None  # the firmware's open zenoh.Session when the bus is on (set before configure())
    # `felfw config validate` and a run-time params check: configure() makes every check it makes at
    # start (files it names may be read) but opens no bus, CAN interface, socket, port or file for writing
    dry_run: bool = False

    def fault(self, code: str, message: str, *, severity: str = "error") -> None:
        """Raise a published fault with a stable code, e.g. 'sensor.stale'."""
        self.faults.raise_fault(self.name, code, message, severity=severity)

    def clear_fault(self, code: str) -> None:
        """Clear this plugin's fault `code` if it is active. A driver clears what its tick found
        well every tick, and almost always nothing is raised: that costs one lookup here."""
        if (self.name, code) in self.faults.active_keys:
            self.faults.clear_fault(self.name, code)


class Plugin:
    """Base class. Subclasses set Params and phase, and override what they need."""

    Params: ClassVar[type[PluginParams]] = PluginParams
    phase: ClassVar[Phase] = Phase.UPDATE

    def __init__(self, params: PluginParams, context: PluginContext) -> None:
        self.params = params
        self.ctx = context
        self.name = context.name
        self.io: dict[str, BoundIn | Signal] = {}  # the bound ports by key, set when the graph is built

    # -- data flow ------------------------------------------------------------------
    reads_every_signal: ClassVar[bool] = False
    """The scheduler gives this plugin a raw In(None) for every signal of the table, keyed by
    its name in self.io (a logger of everything): it sorts after every writer of its phase."""

    def ports(self) -> Mapping[str, Port]:
        """The ports this plugin declares, by key (felfw.ports). Default: the In and Out class
        attributes. Override when the set depends on params; the bound ports are in self.io."""
        return class_ports(type(self))

    def expose_ports(self) -> None:
        """The bound ports (self.io) as the attributes their class declares (self.theta1, ...)."""
        for key in class_ports(type(self)):
            if key in self.io:
                setattr(self, key, self.io[key])

    # -- lifecycle --------------------------------------------------------------------
    def configure(self) -> None:
        """Build the math objects (the ports are bound already). No I/O to actuators; with
        self.ctx.dry_run no I/O at all (every check still made, so validate refuses what start refuses)."""

    def activate(self) -> None:
        """Start working: reset state; from here on outputs are live."""

    def update(self, t: float, dt: float) -> bool | None:
        """One step at time t (s); dt (s) is this plugin's period. Return False on error."""
        return None

    def deactivate(self) -> None:
        """Stop: actuators go neutral. Must not raise."""

    # -- parameters at run time -----------------------------------------------------
    def on_params(self, params: PluginParams) -> None:
        """A validated new params object arrived (between ticks). Default: take it. The scheduler
        has already configured a dry copy with these params; if this raises anyway, the plugin's
        state before the call is restored and the change is refused (a change never kills a plugin)."""
        self.params = params

    def effective(self) -> dict[str, Any]:
        """What configure() derived beyond the params (e.g. ESL's tuned gains), for `felfw config
        show`; called after a dry configure. JSON-able."""
        return {}

    def report(self) -> dict[str, Any]:
        """Figures for `felfw run --json` (e.g. ESL steady-state errors). JSON-able."""
        return {}

    def close(self) -> None:
        """Release resources (files, buses) at exit. Must not raise, also after a configure() that
        failed part-way or ran dry (attributes it sets may be missing)."""
