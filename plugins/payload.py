"""payload.rls: online payload estimate (felfw.estimation.online) and the weighing features
(felfw.estimation.weighing) on the bus.

Reads the angles and cylinder pressures (and the watchdog's safety_payload_ok: while it is 0
the estimate is invalid and not updated); the boom and tool speeds come from a differentiator
plugin when one writes theta1_dot / theta2_dot, else from an internal high-gain observer
(eq. 6.2-6.3). Pitch and roll are used when an IMU plugin writes them (slope correction).

Driver commands are optional boolean inputs acted on at their rising edge: weigh_tare (zero
with the empty implement), weigh_store (add the current load to the total), weigh_undo,
weigh_clear. Each is refused while payload_valid is 0.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from pydantic import Field

from felfw.control.differentiators import HighGainObserver
from felfw.errors import ConfigError, DataError
from felfw.estimation.online import OnlineSettings
from felfw.estimation.methods import DEFAULT_METHOD, FIRMWARE_METHODS, IDENTIFIED
from felfw.plugin import Phase, Plugin, PluginParams
from felfw.safety.flags import flag_up
from felfw.ports import In, Out

_ONLINE = OnlineSettings()
COMMANDS = ("weigh_tare", "weigh_store", "weigh_undo", "weigh_clear")
MEASUREMENTS = ("theta1", "theta2", "p1a", "p1b", "p2a", "p2b")


class PayloadRls(Plugin):
    class Params(PluginParams):
        calibration_file: str = Field(description="payload calibration from `felfw payload calibrate` (YAML); "
                                      "with method identified, the model from `felfw identify -o`")
        method: Literal[FIRMWARE_METHODS] = Field(
            DEFAULT_METHOD, description="calibrated model to run online (identified: the model file's own)")
        # the estimator's own settings (felfw.estimation.online.OnlineSettings): its names and defaults
        forgetting: float = Field(_ONLINE.forgetting, gt=0.9, le=1.0, description="RLS forgetting factor per sample")
        settle_s: float = Field(_ONLINE.settle_s, ge=0, le=5, description="steady motion before the first update [s]")
        fill_zone_deg: float = Field(_ONLINE.fill_zone_deg, ge=0, le=45, description="bottom of the boom stroke where a new fill starts [deg]")
        dump_deg: float = Field(_ONLINE.dump_deg, gt=0, le=180, description="world tool-angle drop that means the load was tipped out [deg]")
        min_steady_s: float = Field(_ONLINE.min_steady_s, ge=0, le=30, description="steady updates before the estimate is trusted [s]")
        max_std_fs_pct: float = Field(_ONLINE.max_std_fs_pct, gt=0, le=10, description="largest std (% FS) of a trusted estimate")
        relief_margin_bar: float = Field(_ONLINE.relief_margin_bar, ge=0, le=100,
                                         description="driving lift pressure this close to the config's relief setting: not steady [bar]")
        differentiator_k1: float = Field(20.0, gt=0, le=500, description="internal HGO k1 when no theta*_dot is published [1/s]")
        target_kg: float | None = Field(None, ge=0, description="weighing target; payload_remaining_kg counts down to it [kg]")

    phase = Phase.UPDATE
    # valid is fresh here: the watchdog's flag says when a measurement is stale
    theta1 = In("rad")
    theta2 = In("rad")
    p1a = In("Pa")
    p1b = In("Pa")
    p2a = In("Pa")
    p2b = In("Pa")
    theta1_dot = In("rad/s", required=False)
    theta2_dot = In("rad/s", required=False)
    pitch = In("rad", required=False, default=0.0)
    roll = In("rad", required=False, default=0.0)
    temperature = In("degC", required=False)
    safety_payload_ok = In("bool", required=False)
    weigh_tare = In("bool", required=False, default=0.0)  # the driver's commands, acted on at a rising edge
    weigh_store = In("bool", required=False, default=0.0)
    weigh_undo = In("bool", required=False, default=0.0)
    weigh_clear = In("bool", required=False, default=0.0)
    payload_est_kg = Out("kg", description="payload in the implement after the tare")
    payload_std_kg = Out("kg", description="its standard deviation")
    payload_valid = Out("bool", description="1 when the estimate can be trusted now")
    payload_total_kg = Out("kg", description="sum of the stored loads")
    payload_loads = Out("1", description="number of stored loads")
    payload_remaining_kg = Out("kg", description="target minus total (invalid without a target)")

    def configure(self):
        from felfw.estimation.calibration_file import read_calibration
        from felfw.estimation.identified_file import identified_model
        from felfw.estimation.online import OnlinePayloadEstimator
        from felfw.estimation.quasi_static import QuasiStaticModel
        from felfw.estimation.regressors import PayloadRegressors
        from felfw.estimation.weighing import Weigher

        p = self.params
        cfg = self.ctx.machine
        where = f"plugins.{self.name}.params.calibration_file"
        regs = PayloadRegressors.from_config(cfg)
        try:
            if p.method == IDENTIFIED:
                model, cal = identified_model(p.calibration_file, regs, cfg.loader.model, cfg.implement.name)
            else:
                calset = read_calibration(p.calibration_file)
        except DataError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if p.method != IDENTIFIED:
            if (calset.loader, calset.implement) != (cfg.loader.model, cfg.implement.name):
                raise ConfigError(f"{where}: calibrated for {calset.loader} + {calset.implement}, "
                                  f"this machine is {cfg.loader.model} + {cfg.implement.name}")
            if p.method not in calset.methods:
                raise ConfigError(f"{where}: holds no calibration of method {p.method}")
            cal = calset.methods[p.method]
            model = QuasiStaticModel.for_calibration(regs, cal)
        settings = OnlineSettings(**p.model_dump(include=ONLINE_PARAMS))
        self.dt = 1.0 / self.ctx.rate_hz
        self.estimator = OnlinePayloadEstimator(model, cal, self.dt, regs.model.boom_range[0], settings, regs.relief_pressure_Pa)
        self.weigher = Weigher(p.target_kg)
        self.meas = tuple(self.io[n] for n in MEASUREMENTS)
        self.commands = {n: self.io[n] for n in COMMANDS if self.io[n].connected}
        self.hgo = (HighGainObserver(p.differentiator_k1, self.dt), HighGainObserver(p.differentiator_k1, self.dt))
        self.out_est, self.out_std, self.out_valid = self.payload_est_kg, self.payload_std_kg, self.payload_valid
        self.out_total, self.out_loads, self.out_remaining = self.payload_total_kg, self.payload_loads, self.payload_remaining_kg
        self._last_cmd = {n: False for n in COMMANDS}
        self.state = None
        self._count_totals()

    def activate(self):
        self.estimator.reset()
        for h in self.hgo:
            h.value = math.nan  # restart on the next sample

    def update(self, t, dt):
        m1, m2, m3, m4, m5, m6 = self.meas  # spelled out: no generator resumed six times a tick, twice
        if not flag_up(self.safety_payload_ok) or not (m1.fresh and m2.fresh and m3.fresh and m4.fresh and m5.fresh
                                                       and m6.fresh):  # no estimate from a faulty sensor
            self.out_est.invalidate(t)
            self.out_std.invalidate(t)
            self.out_valid.set(0.0, t)
            self._publish_totals(t)
            return
        th1, th2, p1a, p1b, p2a, p2b = m1.value, m2.value, m3.value, m4.value, m5.value, m6.value
        # the own observers run every tick, used or not: warm when a differentiator's speed goes stale
        hgo1, hgo2 = self.hgo
        own1, own2 = hgo1.update(th1), hgo2.update(th2)
        v1 = self.theta1_dot.value if self.theta1_dot.fresh else own1
        v2 = self.theta2_dot.value if self.theta2_dot.fresh else own2
        pitch, roll = self.pitch.value, self.roll.value  # stale or absent: level ground
        temp = self.temperature.value  # stale or absent: NaN, the estimator's unknown
        st = self.estimator.step(th1, th2, p1a, p1b, p2a, p2b, v1, v2, pitch, roll, temp)
        self.state = st
        w = self.weigher
        if math.isfinite(st.estimate_kg):
            self.out_est.set(w.net(st.estimate_kg), t)
            self.out_std.set(w.net_std(st.std_kg), t)
        else:
            self.out_est.invalidate(t)
            self.out_std.invalidate(t)
        self.out_valid.set(1.0 if st.valid else 0.0, t)
        if self.commands:  # none wired: most machines
            self._commands(st)
        self._publish_totals(t)

    def _commands(self, st) -> None:
        for name, sig in self.commands.items():
            on = sig.value > 0.5  # stale: its default, off
            if on and not self._last_cmd[name]:
                if self._act(name, st):
                    self._count_totals()
                else:
                    why = "no stored load to undo" if name == "weigh_undo" else "the estimate is not trusted now"
                    self.ctx.fault("payload.refused", f"{name}: refused, {why}", severity="warning")
            self._last_cmd[name] = on

    def _act(self, name: str, st) -> bool:
        w = self.weigher
        if name == "weigh_tare":
            return w.tare(st.estimate_kg, st.std_kg, st.valid)
        if name == "weigh_store":
            return w.store(st.estimate_kg, st.std_kg, st.valid)
        if name == "weigh_undo":
            return w.undo_last()
        w.clear()
        return True

    def _count_totals(self) -> None:
        """The weigher's totals, as published every tick: they change only with a driver's
        command or a new target, so they are counted then, not per tick."""
        w = self.weigher
        self._totals = w.total_kg, float(w.count), w.remaining_kg

    def _publish_totals(self, t) -> None:
        total, loads, remaining = self._totals
        self.out_total.set(total, t)
        self.out_loads.set(loads, t)
        if remaining is None:
            self.out_remaining.invalidate(t)
        else:
            self.out_remaining.set(remaining, t)

    def on_params(self, params):
        old = self.params
        self.params = params
        self.weigher.target_kg = params.target_kg
        self._count_totals()
        if params.model_dump(exclude={"target_kg"}) != old.model_dump(exclude={"target_kg"}):
            self.configure()  # a different model or tuning: start a fresh estimate

    def report(self):
        st = self.state
        out = {"method": self.params.method, **self.weigher.summary()}
        if st is not None:
            out.update(
                estimate_kg=None if not math.isfinite(st.estimate_kg) else round(st.estimate_kg, 2),
                std_kg=round(st.std_kg, 2),
                valid=st.valid,
                resets=st.resets,
            )
        return out


# the params that are the estimator's settings, passed on under their own names
ONLINE_PARAMS = {f.name for f in dataclasses.fields(OnlineSettings)} & set(PayloadRls.Params.model_fields)
