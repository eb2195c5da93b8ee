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

from felfw.config.loader import deep_merge
from felfw.plugin import Phase, Plugin, PluginParams
from felfw.ports import In
from sim.params import PlantParams
from sim.session import JOYSTICK, TRUTH, TRUTH_INDEX, SimSession, plant_outputs

# A valve command as the plant's valve electronics see it: no writer, or invalid, is neutral.
VALVE_COMMAND = In("1", required=False, default=0.0)


class PlantSignals:
    """Writes a plant's samples into its bound output ports (io, by signal name): a sensor that
    sent nothing (None) is left alone, so its stamp ages; the joystick only when it was sampled;
    the truth every tick."""

    def __init__(self, io, measured: list[str], truth: bool = True) -> None:
        self.sensors = [(n, io[n]) for n in measured]
        self.joystick = [(n, io[n]) for n in JOYSTICK]
        self.truth = [(n, io[f"{n}_true"]) for n in TRUTH] + [("payload_kg", io["payload_kg"])] if truth else []
        # write_session's bound setters: sensors in `measured` order, the truth by its place in TRUTH_VALUES
        self._sensor_sets = [out.set for _, out in self.sensors]
        self._truth_sets = [(out.set, TRUTH_INDEX[n]) for n, out in self.truth]

    def write(self, t: float, readings, joystick, truth) -> None:
        for n, out in self.sensors:
            v = readings.get(n)
            if v is not None:
                out.set(v, t)
        if joystick:
            for n, out in self.joystick:
                out.set(joystick[n], t)
        if truth:
            for n, out in self.truth:
                out.set(truth[n], t)

    def write_session(self, t: float, s: SimSession) -> None:
        """write() of an in-process session's tick, from its lists (SimSession.reading_values,
        truth_values: the sensors in `measured` order) rather than dicts."""
        for set_, v in zip(self._sensor_sets, s.reading_values):
            if v is not None:
                set_(v, t)
        joystick = s.joystick
        if joystick:
            for n, out in self.joystick:
                out.set(joystick[n], t)
        tv = s.truth_values
        for set_, i in self._truth_sets:
            set_(tv[i], t)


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
        machine: Optional[int] = Field(None, ge=0, description="a sampled machine of the fleet (sim.machine; 0 = nominal); "
                                                              "default the config's nominal plant")
        calibration: Optional[dict[str, float]] = Field(None, description="what the sensor drivers apply (felfw.drivers.calibration; "
                                                                          "with machine the dealer's calibration, sim.dealer)")

    phase = Phase.READ

    def _session(self) -> SimSession:
        if getattr(self, "session", None) is None:
            p = self.params
            plant, scenario = None, p.scenario
            if p.plant is not None:
                from sim.scenario import load_scenario

                scenario = load_scenario(p.scenario)  # once: its plant section is the base of the overrides
                plant = PlantParams.model_validate(deep_merge(scenario.spec.plant.model_dump(), p.plant))
            self.session = SimSession(
                self.ctx.machine, scenario, seed=p.seed, tick_hz=self.ctx.rate_hz, payload=p.payload,
                effects=p.effects, plant_params=plant, cylinder_extensions=p.cylinder_extensions, rpm_sensor=p.rpm_sensor,
                machine=p.machine, calibration=p.calibration,
            )
        return self.session

    u1 = VALVE_COMMAND
    u2 = VALVE_COMMAND

    def ports(self):
        s = self._session()
        return {**super().ports(),
                **plant_outputs(s.specs, s.measured, joystick_hz=float(self.ctx.machine.sensors.joystick.rate_hz))}

    def configure(self):
        s = self._session()
        self.writer = PlantSignals(self.io, s.measured, truth=True)
        self.k = 0

    def activate(self):
        self.session.start()
        self.k = 0
        self.started = False

    def update(self, t, dt):
        s = self.session
        if self.started:
            self.k += 1
            s.tick(self.k, self.u1.value, self.u2.value)
        self.started = True
        self.writer.write_session(t, s)

    def on_params(self, params):
        """The payload changes live (a fill or dump from outside); the rest applies from the next activation."""
        old, self.params = self.params, params
        s = getattr(self, "session", None)
        if s is not None and params.payload != old.payload and params.payload is not None:
            from sim.profiles import Constant

            s.profiles.payload_kg = Constant(s.scenario.payload_resolver(s.plant.model.full_scale_kg)(params.payload))

    def report(self):
        return self.session.report() if getattr(self, "session", None) is not None else {}
