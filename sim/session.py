"""One simulated run: the plant, the scenario's driver and environment, and the sensors, stepped
tick by tick. The sim.plant plugin, the remote plant and the recorder all drive this class.

tick(k, u1, u2): the valve commands u1, u2 (held since the previous tick) act over
[t_{k-1}, t_k]; the environment (rpm, payload, slope, oil temperature) is held at its value at
t_{k-1} over that interval; then the sensors sample the plant at t_k and the driver's joystick is
read at t_k.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal, Mapping

from felfw.config.schema import MachineConfig
from felfw.drivers.calibration import DelayLine, corrections, delays
from felfw.errors import ConfigError
from felfw.model import GRAVITY_M_PER_S2
from felfw.ports import Out
from sim.params import PlantParams
from sim.plant import PLANT_TRUTH, LoaderPlant
from sim.scenario import Scenario, load_scenario
from sim.sensors import SensorErrors, SensorSet, SensorSpec, build_sensors, sensor_specs, with_events

if TYPE_CHECKING:  # pragma: no cover
    from sim.machine import Machine

Effects = Literal["scenario", "none", "all"]
JOYSTICK = ("joy_boom", "joy_tool", "esl_enable")
# the plant's true values published as <name>_true (plus payload_kg)
TRUTH = ("theta1", "theta2", "theta1_dot", "theta2_dot", "gamma", "p1a", "p1b", "p2a", "p2b", "ps", "ppb", "x1", "x2",
         "pitch", "roll", "rpm", "temperature")
_TRUTH_UNITS = {"theta1_dot": "rad/s", "theta2_dot": "rad/s", "gamma": "rad"}
# SimSession.truth_values, in this order: the plant's, the attitude from the ground profile, the IMU's
TRUTH_VALUES = (*PLANT_TRUTH, "imu_ax", "imu_ay", "imu_az", "imu_wx", "imu_wy", "imu_wz")
TRUTH_INDEX = {n: i for i, n in enumerate(TRUTH_VALUES)}
_PITCH, _ROLL, _THETA1, _GAMMA = (TRUTH_INDEX[n] for n in ("pitch", "roll", "theta1", "gamma"))


def measured_signals(specs: dict[str, SensorSpec], cylinder_extensions: bool = True, rpm_sensor: bool = True) -> list[str]:
    """The sensors fitted: all of loaders.json, less the optional extensions and the rpm if absent."""
    return [n for n in specs if (cylinder_extensions or n not in ("x1", "x2")) and (rpm_sensor or n != "rpm")]


def plant_outputs(specs: dict[str, SensorSpec], measured: list[str], truth: bool = True,
                  joystick_hz: float | None = None) -> dict[str, Out]:
    """The output ports of a plant in the firmware, by signal name: sensors (at their own rates),
    the driver's joystick, the truth."""
    out = {n: Out(specs[n].unit, description=f"simulated {specs[n].group} sensor", rate_hz=specs[n].rate_hz)
           for n in measured}
    out["joy_boom"] = Out("1", description="driver's boom joystick (+ = lift)", rate_hz=joystick_hz)
    out["joy_tool"] = Out("1", description="driver's tool joystick (+ = tilt in)", rate_hz=joystick_hz)
    out["esl_enable"] = Out("bool", description="driver's ESL switch", rate_hz=joystick_hz)
    if truth:
        for n in TRUTH:
            unit = _TRUTH_UNITS.get(n) or specs[n].unit
            out[f"{n}_true"] = Out(unit, plane="truth", description=f"simulator's true {n}")
        out["payload_kg"] = Out("kg", plane="truth", description="simulator's true payload")
    return out


_NO_CALIBRATION = {"theta1_offset_deg": 0.0, "theta2_offset_deg": 0.0, "theta1_gain": 1.0, "theta2_gain": 1.0, "x1_gain": 1.0, "x1_offset_m": 0.0, "x2_gain": 1.0,
                   "x2_offset_m": 0.0, "pitch_offset_deg": 0.0, "roll_offset_deg": 0.0}


def _driver_corrections(cal: Mapping[str, float]) -> tuple[tuple[str, float, float], ...]:
    """(signal, gain, offset) the sensor drivers apply: the calibration section's gains and
    offsets of the angles, extensions and pressures (felfw.drivers.calibration, as can.sensors),
    the IMU mounting (as imu.xsens)."""
    out = [(n, g, o) for n, (g, o) in corrections(cal).items()]
    out.append(("pitch", 1.0, -math.radians(cal["pitch_offset_deg"])))
    out.append(("roll", 1.0, -math.radians(cal["roll_offset_deg"])))
    return tuple((n, g, o) for n, g, o in out if (g, o) != (1.0, 0.0))


def machine_sensor_errors(machine, errors: Mapping[str, SensorErrors]) -> dict[str, SensorErrors]:
    """The scenario's sensor errors on top of the machine's own (offsets, gains, latencies add)."""
    out = dict(errors)
    for name, e in machine.sensors.items():
        base = out.get(name, SensorErrors())
        out[name] = base.model_copy(update={"offset": base.offset + e.get("offset", 0.0), "gain": base.gain + e.get("gain", 0.0),
                                            "delay_s": base.delay_s + e.get("delay_s", 0.0)})
    return out


class SimSession:
    def __init__(
        self,
        cfg: MachineConfig,
        scenario: Scenario | str,
        *,
        seed: int = 0,
        tick_hz: float | None = None,
        payload: Any = None,
        effects: Effects = "scenario",
        plant_params: PlantParams | None = None,
        cylinder_extensions: bool = True,
        rpm_sensor: bool = True,
        machine: "Machine | int | None" = None,
        calibration: Mapping[str, float] | None = None,
    ) -> None:
        """machine: a sampled machine (sim.machine) or its number; None is the config's nominal
        plant. With a machine the sensors send what that machine's sensors read, through what
        their drivers apply: `calibration` (the dealer's, sim.dealer; default the config's
        calibration section), as can.sensors and imu.xsens do on the cab computer."""
        self.cfg = cfg
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        self.tick_hz = float(tick_hz or cfg.scheduler.rate_hz)
        self.dt = 1.0 / self.tick_hz
        spec = self.scenario.spec
        params = plant_params or spec.plant
        errors = with_events(spec.sensors, spec.sensor_events, seed)
        if effects == "none":
            params = params.without_hidden_effects()
            errors = {n: e.model_copy(update={"offset": 0.0, "gain": 0.0, "delay_s": 0.0}) for n, e in errors.items()}
        elif effects == "all":
            params = params.with_hidden_effects()
        self.effects = effects
        if isinstance(machine, int) and not isinstance(machine, bool):
            from sim.machine import draw

            machine = draw(cfg.loader.model, cfg.implement.name, machine, cfg=cfg)
        self.machine = machine
        self.calibration: dict[str, float] | None = None
        if machine is None:
            self.plant = LoaderPlant.from_config(cfg, params)
        else:
            self.plant = self._machine_plant(machine, params, payload)
            errors = machine_sensor_errors(machine, errors)
        if machine is not None or calibration is not None:
            # the nominal machine's sensors read true: its drivers apply a calibration only when given one
            self.calibration = {**_NO_CALIBRATION, **(cfg.calibration.model_dump() if calibration is None else calibration)}
        model = self.plant.model
        self.profiles = self.scenario.profiles(model.full_scale_kg, payload)
        self.specs: dict[str, SensorSpec] = sensor_specs(cfg.section_dict("sensors"))
        self.measured = measured_signals(self.specs, cylinder_extensions, rpm_sensor)
        self.sensors = build_sensors(self.specs, errors, self.tick_hz, seed, self.measured)
        self.sensor_set = SensorSet(self.sensors, TRUTH_INDEX)
        place = {n: i for i, n in enumerate(self.sensor_set.names)}
        self._driver = tuple((place[n], gain, offset) for n, gain, offset in _driver_corrections(self.calibration)
                             if n in place) if self.calibration is not None else ()
        self._delayed = tuple((place[n], DelayLine(d)) for n, d in delays(self.calibration).items()
                              if n in place) if self.calibration is not None else ()
        js = self.cfg.sensors.joystick.rate_hz
        self.joy_every = max(1, int(round(self.tick_hz / js)))
        self.operator = self.scenario.operator(self.tick_hz)
        # this tick's samples: values by name in TRUTH_VALUES / sensor_set.names order (the dicts
        # `truth` and `readings` are built from them when asked)
        self.truth_values: list[float] = []
        self.reading_values: list[float | None] = []
        self._truth: dict[str, float] | None = {}
        self._readings: dict[str, float | None] | None = {}
        self.joystick: dict[str, float | None] = {}
        self.k = -1
        self.t = 0.0
        self._pitch_prev = self._roll_prev = 0.0
        self._felt = (math.nan, math.nan, 0.0, 0.0, 0.0)  # (pitch, roll, the IMU's gravity there: ax, ay, az)

    def _machine_plant(self, machine, params: PlantParams, payload: Any) -> LoaderPlant:
        """The sampled machine's plant: its true sections, its effects over the scenario's plant
        section, and this run's payload COG (drawn per load: the scenario and its payload)."""
        from felfw.model import LoaderModel
        from sim.hydraulics import HydraulicsParams

        load = f"{self.scenario.name}/{self.scenario.spec.payload if payload is None else payload}"
        model = LoaderModel.from_sections(machine.loader_section, machine.implement_for_load(load))
        hyd = HydraulicsParams.from_section(machine.hydraulics_section, f"machine {machine.k} hydraulics")
        if machine.plant is not None:
            mp = machine.plant
            fr = params.friction.model_copy(update={"seal": mp.friction.seal, "lift": mp.friction.lift, "tilt": mp.friction.tilt})
            params = params.model_copy(update={"friction": fr, "hydraulics": mp.hydraulics, "oil_temperature": mp.oil_temperature})
        return LoaderPlant(model, hyd, params)

    # ------------------------------------------------------------------------------------
    def start(self) -> None:
        """Put the plant at the scenario's initial pose, at rest, and take the t = 0 samples."""
        p, plant = self.profiles, self.plant
        pitch, roll = p.pitch.value(0.0), p.roll.value(0.0)
        th1, th2, gamma = self.scenario.initial_angles(pitch)
        if self.operator is not None:  # the machine starts where the log starts
            log = self.operator.log
            th1 = log.theta1[0]
            if log.gamma is not None:
                th2, gamma = None, log.gamma[0]
        if th2 is None:
            th2 = plant.model.kinematics.theta2_for_gamma(gamma, th1, pitch)
        lo, hi = plant.model.tool_range
        if not lo <= th2 <= hi:
            raise ConfigError(
                f"{self.scenario.source}: initial tool angle theta2 = {math.degrees(th2):.1f} deg is outside the "
                f"tool range {math.degrees(lo):.0f}..{math.degrees(hi):.0f} deg of {plant.model.loader.model}"
            )
        self._set_environment(0.0)
        plant.reset(th1, th2, payload_kg=p.payload_kg.value(0.0), pitch=pitch, roll=roll)
        self._pitch_prev, self._roll_prev = pitch, roll
        self.k, self.t = 0, 0.0
        self._sample(0, 0.0)

    def _set_environment(self, t: float) -> None:
        p, inp = self.profiles, self.plant.inputs
        inp.rpm = p.rpm.value(t)
        inp.payload_kg = max(0.0, p.payload_kg.value(t))
        inp.pitch = p.pitch.value(t)
        inp.roll = p.roll.value(t)
        inp.temperature = p.temperature.value(t)

    def tick(self, k: int, u1: float, u2: float) -> None:
        """Advance to tick k (k = previous + 1) with the commands held over the interval."""
        if k != self.k + 1:
            raise RuntimeError(f"sim tick {k} after {self.k}: ticks must follow each other")
        t_prev = self.t
        self._set_environment(t_prev)
        inp = self.plant.inputs
        inp.u1 = u1 if math.isfinite(u1) else 0.0
        inp.u2 = u2 if math.isfinite(u2) else 0.0
        self.plant.advance(self.dt)
        self.k, self.t = k, k * self.dt
        self._sample(k, self.t)

    # ------------------------------------------------------------------------------------
    def _sample(self, k: int, t: float) -> None:
        p = self.profiles
        tv = self.plant.truth_values()
        pitch, roll = p.pitch.value(t), p.roll.value(t)
        tv[_PITCH], tv[_ROLL] = pitch, roll
        # a standing tractor: the IMU feels gravity only; rates from the ground profile
        if pitch != self._felt[0] or roll != self._felt[1]:
            g = GRAVITY_M_PER_S2
            self._felt = (pitch, roll, g * math.sin(pitch), g * math.cos(pitch) * math.sin(roll),
                          g * math.cos(pitch) * math.cos(roll))
        felt = self._felt
        tv += (felt[2], felt[3], felt[4],
               (roll - self._roll_prev) * self.tick_hz if k else 0.0,
               -(pitch - self._pitch_prev) * self.tick_hz if k else 0.0,  # nose up is -y (y to the left)
               0.0)
        self._pitch_prev, self._roll_prev = pitch, roll
        self.truth_values = tv
        self.reading_values = values = self.sensor_set.sample(k, t, tv)
        for i, gain, offset in self._driver:
            v = values[i]
            if v is not None:
                values[i] = gain * v + offset
        for i, line in self._delayed:  # after the gains, as can.sensors
            if values[i] is not None:
                line.push(t, values[i])
            due = line.release(t)
            values[i] = None if due is None else due[1]
        self._truth = self._readings = None
        op = self.operator
        if op is not None:
            op.see(tv[_THETA1], tv[_GAMMA])
        if k % self.joy_every == 0:
            esl = p.esl_enable.value(t)
            boom, tool = op.levers(t) if op is not None else (p.joy_boom.value(t), None)
            self.joystick = {
                "joy_boom": min(1.0, max(-1.0, boom)),
                "joy_tool": min(1.0, max(-1.0, p.joy_tool.value(t) if tool is None else tool)),
                "esl_enable": 1.0 if esl >= 0.5 else 0.0,
            }
        else:
            self.joystick = {}

    @property
    def truth(self) -> dict[str, float]:
        """This tick's true values by name (TRUTH_VALUES), SI."""
        if self._truth is None:
            self._truth = dict(zip(TRUTH_VALUES, self.truth_values))
        return self._truth

    @property
    def readings(self) -> dict[str, float | None]:
        """This tick's sensor readings by name, None where a sensor sent nothing."""
        if self._readings is None:
            self._readings = dict(zip(self.sensor_set.names, self.reading_values))
        return self._readings

    def report(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario.name,
            **({"machine": self.machine.k} if self.machine is not None else {}),
            "effects": self.effects,
            "sim_s": round(self.t, 6),
            "sensor_samples": {n: self.sensor_set.sent(n) for n in self.sensors},
            "dropped": {n: s.dropped for n, s in self.sensors.items() if s.dropped},
        }

