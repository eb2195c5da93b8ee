"""Small core plugins: a constant source, a passthrough, and manual valve control."""

from __future__ import annotations

import math

from pydantic import Field, field_validator

from felfw.plugin import Phase, Plugin, PluginParams
from felfw.signals import Output, fresh


class ConstantSource(Plugin):
    """Writes a constant (or a sine, for tests and benchmarks) on one signal."""

    class Params(PluginParams):
        signal: str = Field(description="output signal name")
        unit: str = Field("1", description="unit of the output")
        value: float = Field(0.0, description="constant value, in the unit")
        amplitude: float = Field(0.0, description="sine amplitude added to value, in the unit")
        frequency_hz: float = Field(0.0, ge=0, description="sine frequency [Hz]")

    phase = Phase.READ

    def outputs(self):
        return [Output(self.params.signal, self.params.unit)]

    def configure(self):
        self.out = self.ctx.signals[self.params.signal]

    def update(self, t, dt):
        p = self.params
        self.out.set(p.value + p.amplitude * math.sin(2 * math.pi * p.frequency_hz * t), t)


class Passthrough(Plugin):
    """output = gain x input (+ offset); the output is invalid while the input is."""

    class Params(PluginParams):
        input: str
        output: str
        unit: str = "1"
        gain: float = Field(1.0, description="output per unit input")
        offset: float = Field(0.0, description="added after the gain, in the output unit")

    def inputs(self):
        return [self.params.input]

    def outputs(self):
        return [Output(self.params.output, self.params.unit)]

    def configure(self):
        self.i = self.ctx.signals[self.params.input]
        self.o = self.ctx.signals[self.params.output]

    def update(self, t, dt):
        if self.i.valid:
            self.o.set(self.params.gain * self.i.value + self.params.offset, t)
        else:
            self.o.invalidate(t)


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

    def inputs(self):
        return [{"boom": "joy_boom", "tool": "joy_tool"}[s] for s in self.params.sections]

    def outputs(self):
        return [Output({"boom": "u1", "tool": "u2"}[s], "1", plane="cmd", safe=0.0,
                       description=f"{s} section command, normalised current") for s in self.params.sections]

    def configure(self):
        s = self.ctx.signals
        self.pairs = [(s[{"boom": "joy_boom", "tool": "joy_tool"}[x]], s[{"boom": "u1", "tool": "u2"}[x]])
                      for x in self.params.sections]

    def update(self, t, dt):
        timeout = self.params.joystick_timeout_s
        for joy, out in self.pairs:
            if fresh(joy, t, timeout):
                out.set(min(1.0, max(-1.0, joy.value)), t)
            else:
                out.set(0.0, t)

    def deactivate(self):
        for _, out in self.pairs:
            out.value = 0.0
