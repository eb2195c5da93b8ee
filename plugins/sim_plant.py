"""`sim.plant`: the simulated loader in-process (sim-in-the-loop, phase READ).

Each update(t, dt) integrates the plant from t - dt to t with the valve commands u1, u2 of the
previous tick (optional inputs: without a writer the valves stay neutral), then writes what the
sensors measured at t, the driver's joystick and ESL switch, and the ground truth
(`<name>_true`, `payload_kg`). A sensor that sends nothing this tick (slower rate, dropout) leaves
its signal untouched, so its stamp ages as on the machine.
"""

from __future__ import annotations

from typing import Any, Literal, Optional, Union

from pydantic import Field

from felfw.plugin import Phase, Plugin, PluginParams
from felfw.signals import Output
from sim.params import PlantParams
from sim.session import JOYSTICK, TRUTH, SimSession

_TRUTH_UNITS = {"theta1_dot": "rad/s", "theta2_dot": "rad/s", "gamma": "rad"}


class SimPlant(Plugin):
    class Params(PluginParams):
        scenario: str = Field("lift-medium", description="scenario name (felfw sim --list) or path to a scenario YAML")
        seed: int = Field(0, ge=0, description="random seed of the sensor noise and faults")
        payload: Optional[Union[float, str]] = Field(None, description="payload override: empty, half, full or kg")
        effects: Literal["scenario", "none", "all"] = Field(
            "scenario", description="hidden effects: as the scenario says, none (the firmware's model), or all on"
        )
        plant: Optional[dict[str, Any]] = Field(None, description="sim.params.PlantParams overrides (friction, substep_s, ...)")
        cylinder_extensions: bool = Field(True, description="the optional x1, x2 sensors are fitted")
        rpm_sensor: bool = Field(True, description="engine rpm is on the bus (it may be absent)")

    phase = Phase.READ

    def _session(self) -> SimSession:
        if getattr(self, "session", None) is None:
            p = self.params
            plant = None
            if p.plant is not None:
                from sim.scenario import load_scenario

                base = load_scenario(p.scenario).spec.plant.model_dump()
                plant = PlantParams.model_validate(_deep_merge(base, p.plant))
            self.session = SimSession(
                self.ctx.machine, p.scenario, seed=p.seed, tick_hz=self.ctx.rate_hz, payload=p.payload,
                effects=p.effects, plant_params=plant, cylinder_extensions=p.cylinder_extensions, rpm_sensor=p.rpm_sensor,
            )
        return self.session

    def optional_inputs(self):
        return ["u1", "u2"]

    def outputs(self):
        s = self._session()
        out = [Output(n, s.specs[n].unit, description=f"simulated {s.specs[n].group} sensor") for n in s.measured]
        out += [Output("joy_boom", "1", description="driver's boom joystick (+ = lift)"),
                Output("joy_tool", "1", description="driver's tool joystick (+ = tilt in)"),
                Output("esl_enable", "bool", description="driver's ESL switch")]
        for n in TRUTH:
            unit = _TRUTH_UNITS.get(n) or s.specs[n].unit
            out.append(Output(f"{n}_true", unit, plane="truth", description=f"simulator's true {n}"))
        out.append(Output("payload_kg", "kg", plane="truth", description="simulator's true payload"))
        return out

    def configure(self):
        s = self._session()
        sig = self.ctx.signals
        self.u1, self.u2 = sig.get("u1"), sig.get("u2")
        self.sensor_out = [(n, sig[n]) for n in s.measured]
        self.joy_out = [(n, sig[n]) for n in JOYSTICK]
        self.truth_out = [(n, sig[f"{n}_true"]) for n in TRUTH] + [("payload_kg", sig["payload_kg"])]
        self.k = 0

    def activate(self):
        self.session.start()
        self.k = 0
        self.started = False

    def update(self, t, dt):
        s = self.session
        if self.started:
            self.k += 1
            u1 = self.u1.value if self.u1 is not None and self.u1.valid else 0.0
            u2 = self.u2.value if self.u2 is not None and self.u2.valid else 0.0
            s.tick(self.k, u1, u2)
        self.started = True
        stamp = t
        readings = s.readings
        for n, out in self.sensor_out:
            v = readings[n]
            if v is not None:
                out.set(v, stamp)
        joy = s.joystick
        if joy:
            for n, out in self.joy_out:
                out.set(joy[n], stamp)
        truth = s.truth
        for n, out in self.truth_out:
            out.set(truth[n], stamp)

    def report(self):
        return self.session.report() if getattr(self, "session", None) is not None else {}


def _deep_merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
