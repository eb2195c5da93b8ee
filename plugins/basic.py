"""Small core plugins: a constant source, a passthrough, and manual valve control."""

from __future__ import annotations

import math

from pydantic import Field, field_validator

from felfw.plugin import Phase, Plugin, PluginParams
from felfw.control.valve import lever_position
from felfw.ports import In, Out, param


class ConstantSource(Plugin):
    """Writes a constant (or a sine, for tests and benchmarks) on one signal."""

    class Params(PluginParams):
        signal: str = Field(description="output signal name")
        unit: str = Field("1", description="unit of the output")
        value: float = Field(0.0, description="constant value, in the unit")
        amplitude: float = Field(0.0, description="sine amplitude added to value, in the unit")
        frequency_hz: float = Field(0.0, ge=0, description="sine frequency [Hz]")

    phase = Phase.READ
    out = Out(param("unit"), name=param("signal"))

    def update(self, t, dt):
        p = self.params
        self.out.set(p.value + p.amplitude * math.sin(2 * math.pi * p.frequency_hz * t), t)


class Passthrough(Plugin):
    """output = gain x input (+ offset); the output is invalid while the input is."""

    class Params(PluginParams):
        input: str
        output: str
        unit: str = Field("1", description="unit of the output")
        input_unit: str | None = Field(None, description="unit of the input (a gain converts); default: unit")
        gain: float = Field(1.0, description="output per unit input")
        offset: float = Field(0.0, description="added after the gain, in the output unit")

        @property
        def unit_in(self) -> str:
            return self.input_unit or self.unit

    i = In(param("unit_in"), name=param("input"))
    o = Out(param("unit"), name=param("output"))

    def update(self, t, dt):
        if self.i.fresh:
            self.o.set(self.params.gain * self.i.value + self.params.offset, t)
        else:
            self.o.invalidate(t)


SECTIONS = {"boom": ("joy_boom", "u1"), "tool": ("joy_tool", "u2")}  # section: (lever, command)


class ManualControl(Plugin):
    """The driver's joystick straight to the valve sections (no self-levelling).

    joy_boom -> u1 (lift section), joy_tool -> u2 (tilt section), each clamped to the
    command range. A stale or invalid joystick gives neutral: the loader never moves by itself.
    """

    class Params(PluginParams):
        sections: list[str] = Field(["boom", "tool"], description="which sections to drive: boom, tool")
        joystick_timeout_s: float = Field(0.1, gt=0, le=2, description="older joystick samples mean neutral [s]")

        @field_validator("sections")
        @classmethod
        def _known(cls, v):
            bad = [s for s in v if s not in ("boom", "tool")]
            if bad or not v:
                raise ValueError(f"expected a non-empty list of boom, tool; got {v}")
            return v

    def ports(self):
        out = {}
        for s in self.params.sections:
            joy, cmd = SECTIONS[s]
            out[joy] = In("1", timeout_s=param("joystick_timeout_s"), default=0.0)
            out[cmd] = Out("1", plane="cmd", safe=0.0, description=f"{s} section command, normalised current")
        return out

    def configure(self):
        self.pairs = [(self.io[SECTIONS[s][0]], self.io[SECTIONS[s][1]]) for s in self.params.sections]

    def update(self, t, dt):
        for joy, out in self.pairs:
            out.set(lever_position(joy.value), t)  # a stale joystick is its default, a non-finite one neutral

    def deactivate(self):
        for _, out in self.pairs:
            out.value = 0.0
