"""Electronic self-levelling plugins (thesis chapter 4, issue 4). Thin wrappers around
felfw.control: `esl.gamma` computes the implement angle, `esl.controller` drives the tilt
section with one of the laws (param `controller`). docs/esl.md has the design.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, model_validator

from felfw.control.boom_damping import OilSpringDamping
from felfw.control.boom_rate import ValveFlowBoomRate
from felfw.control.esl_metrics import STEADY_SETTLE_S, SteadyErrorTracker
from felfw.control.differentiators import HighGainObserver
from felfw.control.feedforward import FlowRatioFeedForward
from felfw.control.tilt_supply import TiltSupplySpeed
from felfw.control.lift_metering import LiftMetering
from felfw.control.observers import ExtendedStateObserver
from felfw.control.operating_point import ValveStack
from felfw.control.self_levelling import ModeSchedule, SelfLevelling
from felfw.control.laws import CONTROLLER_NAMES, ESL_CONTROLLERS, SCHEDULED
from felfw.control.tilt_controllers import (
    ADRCController, ADRCGains, PController, PGains, PIController, PIGains, ProposedController,
    ProposedGains, SlidingModeController, SMCGains, STSMCGains, SuperTwistingController,
)
from felfw.control.tuning import SCHEDULE_LEVELS, TuningResult, hold_payload
from felfw.control.tuning_cache import cached_schedule
from felfw.control.valve import TiltValveMap, lever_position
from felfw.control.valve_flow_calibration import tilt_dead_zone
from felfw.errors import ConfigError
from felfw.model import LoaderModel
from felfw.plugin import Phase, Plugin, PluginParams
from felfw.live import LIVE
from felfw.safety.end_stops import EndStopGuard
from felfw.safety.flags import flag_up
from felfw.ports import In, Out, param

LawName = Literal[CONTROLLER_NAMES]


class EslGamma(Plugin):
    """gamma = theta1 + theta2 - 90 deg (eq. 3.14), plus the tractor pitch in the world frame."""

    class Params(PluginParams):
        frame: Literal["world", "tractor"] = Field("world", description="hold gamma in the world frame (needs pitch) "
                                                   "or in the tractor frame")
        timeout_s: float = Field(0.05, gt=0, le=2, description="an input older than this makes gamma invalid [s]")

    phase = Phase.UPDATE
    theta1 = In("rad", timeout_s=param("timeout_s"))
    theta2 = In("rad", timeout_s=param("timeout_s"))

    def ports(self):
        out = dict(super().ports())
        if self.params.frame == "world":
            out["pitch"] = In("rad", timeout_s=param("timeout_s"))
        out["gamma"] = Out("rad", description=f"implement angle in the {self.params.frame} frame (eq. 3.14)")
        return out

    def configure(self):
        self.pitch = self.io.get("pitch")  # None in the tractor frame
        self.gamma = self.io["gamma"]
        self.kin = LoaderModel.from_config(self.ctx.machine).kinematics

    def update(self, t, dt):
        pitch = self.pitch
        if not (self.theta1.fresh and self.theta2.fresh and (pitch is None or pitch.fresh)):
            self.gamma.invalidate(t)
            return
        self.gamma.set(self.kin.gamma(self.theta1.value, self.theta2.value, pitch.value if pitch is not None else 0.0), t)


# Defaults of the baseline laws: the best of a sweep on RL-80 + bucket-200 (docs/esl.md): higher
# gains ring with a full bucket (the boom mode), lower ones leave more error.
class PParams(PluginParams):
    kp: float = Field(8.0, gt=0, le=100, description="proportional gain, 1/s (tilt rate per rad of error)")


class PIParams(PluginParams):
    kp: float = Field(8.0, gt=0, le=100, description="1/s")
    ki: float = Field(12.0, ge=0, le=1000, description="1/s^2")
    tracking_time_s: float = Field(0.05, gt=0, le=10, description="anti-windup / bumpless back-calculation time [s]")


class SMCParams(PluginParams):
    k: float = Field(6.0, ge=0, le=100, description="linear part, 1/s")
    rho: float = Field(0.15, gt=0, le=5, description="switching gain, rad/s: must dominate the boom rate")
    width_deg: float = Field(1.0, gt=0, le=10, description="sigmoid boundary of eq. 4.26 [deg]; narrower chatters")


class STSMCParams(PluginParams):
    lipschitz: float = Field(0.2, gt=0, le=100, description="bound on the disturbance's rate of change, rad/s^2; larger chatters")
    tracking_time_s: float = Field(0.05, gt=0, le=10, description="[s]")


class ADRCParams(PluginParams):
    """None = the proposed law's tuning row (the same limits from the boom mode and the delay)."""

    kp: float | None = Field(None, gt=0, le=100, description="controller bandwidth, 1/s")
    observer_bandwidth: float | None = Field(None, gt=0, le=500, description="ESO bandwidth, rad/s")


class ProposedParams(PluginParams):
    """None = from the vector-Lyapunov tuning of this machine (felfw esl tune)."""

    k: float | None = Field(None, gt=0, le=100, description="proportional gain, 1/s")
    observer_bandwidth: float | None = Field(None, gt=0, le=500, description="disturbance observer, rad/s")
    rho: float | None = Field(None, ge=0, le=5, description="relay amplitude, rad/s")
    relay_width_deg: float | None = Field(None, ge=0, le=10, description="relay sigmoid width [deg]; 0 = pure relay")


class ScheduleParams(PluginParams):
    lowering: LawName = "proposed"
    lifting: LawName = "pi"
    stationary: LawName = "proposed"
    # the laws (lowering, lifting, stationary) are built at start; the thresholds and the blend are LIVE
    on_rate_deg_s: float = Field(1.0, gt=0, le=90, description="boom rate that starts a motion mode [deg/s]",
                                 json_schema_extra=LIVE)
    off_rate_deg_s: float = Field(0.4, gt=0, le=90, description="boom rate below which the boom counts as still [deg/s]",
                                  json_schema_extra=LIVE)
    blend_s: float = Field(0.2, ge=0, le=5, description="bumpless switch: blend time between laws [s]",
                           json_schema_extra=LIVE)

    @model_validator(mode="after")
    def _hysteresis(self):
        if not self.off_rate_deg_s < self.on_rate_deg_s:  # ModeSchedule's rule: a band, not a flicker
            raise ValueError(f"off_rate_deg_s = {self.off_rate_deg_s:g} must be below on_rate_deg_s = {self.on_rate_deg_s:g}")
        return self


class ValveParams(PluginParams):
    """None = the middle of the bounds the tuning finds over the working domain."""

    speed_in_m_per_s: float | None = Field(None, gt=0, le=5, description="tilt cylinder speed at full tilt-in opening")
    speed_out_m_per_s: float | None = Field(None, gt=0, le=5, description="at full tilt-out opening")
    dead_zone_compensation: bool = True
    supply_scaling: bool = Field(True, description="scale the speeds by the tilt's orifice flow at the measured ps, "
                                 "p2a, p2b (3.1-3.4; felfw.control.tilt_supply); false: the fixed speeds")


def machine_schedule(cfg, bound_deg: float, by_payload: bool = True) -> tuple[tuple[float, TuningResult], ...]:
    """The tuning rows of this machine, ((payload_max_kg, TuningResult), ...), lightest first;
    cached in memory and on disk per machine config and tuning code (felfw.control.tuning_cache)."""
    return cached_schedule(cfg, bound_deg, SCHEDULE_LEVELS if by_payload else (1.0,), objective="tightest")


class EslController(Plugin):
    """Self-levelling on the tilt section: u2 from gamma, the driver's switch and tilt joystick.

    controller: one law for every boom motion, or `scheduled` (linear while lifting, proposed
    while lowering, as the thesis found; bumpless). While ESL is off the driver's tilt
    joystick passes straight to u2 (this plugin owns u2; core.manual drives the boom only).
    """

    class Params(PluginParams):
        controller: Literal[ESL_CONTROLLERS] = SCHEDULED
        schedule: ScheduleParams = ScheduleParams()
        # LIVE: taken while running, from the next tick, the laws keeping their integrators and
        # observers (on_params); any other field is taken at start (felfw.config.changes refuses it)
        feedforward: bool = Field(True, description="boom-rate feed-forward through the flow ratio of eq. 4.4",
                                  json_schema_extra=LIVE)
        feedforward_gain: float = Field(1.0, ge=0, le=1.5, description="fraction of the geometric requirement",
                                        json_schema_extra=LIVE)
        joystick_deadband: float = Field(0.05, ge=0, lt=1, description="tilt joystick beyond this overrides ESL",
                                         json_schema_extra=LIVE)
        hold_band_deg: tuple[float, float] | None = Field((0.08, 0.2), description="standstill hold: tilt neutral once the "
                                                          "boom has been still 0.3 s and the filtered error is within (enter, exit) "
                                                          "[deg]; null: no hold", json_schema_extra=LIVE)
        joystick_timeout_s: float = Field(0.1, gt=0, le=2, description="older joystick/switch samples: neutral [s]")
        input_timeout_s: float = Field(0.05, gt=0, le=2, description="older gamma/theta samples are a fault [s]")
        boom_rate_k1: float | None = Field(None, gt=0, le=1000, description="HGO gain of the boom-rate estimate "
                                           "(mode, feed-forward), 1/s; None = the tuning's (below the boom mode)")
        boom_rate_from_valve: bool = Field(True, description="the boom rate from the lift command and the lift "
                                           "valve's flow (3.1-3.4), corrected by the angle; false: the angle alone",
                                           json_schema_extra=LIVE)
        boom_rate_accel_lead_s: float = Field(0.0, ge=0, le=0.5, description="the boom rate is taken this far ahead "
                                              "along its slope while the lift drives, its spool settled (the tilt's "
                                              "answer lag; felfw.control.boom_rate) [s]; 0: not (off by default: "
                                              "docs/esl.md, the boom's rocking)")
        boom_damping_gain: float = Field(2.0, ge=-5, le=5, description="active damping of the boom's oil-spring "
                                         "mode: tilt rate per boom rate of chamber a's oil spring from the measured "
                                         "p1a (felfw.control.boom_damping, eq. D1); 0: off")
        boom_damping_lag_s: float = Field(0.05, gt=0, le=1, description="first-order lag of that tilt rate [s]")
        rpm_timeout_s: float = Field(0.5, gt=0, le=10, description="older rpm samples: the pump flow is unknown [s]")
        tuning_bound_deg: float = Field(0.25, gt=0, le=10, description="ultimate bound the automatic tuning aims at [deg]; "
                                        "it takes the smallest bound the machine can guarantee")
        schedule_by_payload: bool = Field(True, description="pick the tuning row by the load the lift holds at engage "
                                          "(needs p1a, p1b; without them: the full-scale row); live: the next engage",
                                          json_schema_extra=LIVE)
        payload_margin: float = Field(0.15, ge=0, le=1, description="added to the hold estimate, fraction of full "
                                      "scale; live: the next engage", json_schema_extra=LIVE)
        valve: ValveParams = ValveParams()
        # the laws' gains, every one of them (a law the schedule does not run takes them at start)
        p: PParams = Field(PParams(), json_schema_extra=LIVE)
        pi: PIParams = Field(PIParams(), json_schema_extra=LIVE)
        smc: SMCParams = Field(SMCParams(), json_schema_extra=LIVE)
        stsmc: STSMCParams = Field(STSMCParams(), json_schema_extra=LIVE)
        adrc: ADRCParams = Field(ADRCParams(), json_schema_extra=LIVE)
        proposed: ProposedParams = Field(ProposedParams(), json_schema_extra=LIVE)
        end_stop_guard: bool = Field(True, description="ESL's own command never drives the tilt into its stop",
                                     json_schema_extra=LIVE)
        end_stop_margin_deg: float = Field(3.0, gt=0, le=30, description="ESL's tilt opening falls to zero over this "
                                           "distance before the tool-angle / tilt-stroke end stop [deg]",
                                           json_schema_extra=LIVE)
        end_stop_clearance_deg: float = Field(1.0, ge=0, le=10, description="where it reaches zero, short of the stop "
                                              "[deg]", json_schema_extra=LIVE)
        report_settle_s: float = Field(STEADY_SETTLE_S, gt=0, le=30,
                                       description="steady-state windows start this long after a boom command change [s]")

    phase = Phase.UPDATE
    gamma = In("rad", timeout_s=param("input_timeout_s"))
    theta1 = In("rad", timeout_s=param("input_timeout_s"))
    theta2 = In("rad", timeout_s=param("input_timeout_s"))
    esl_enable = In("bool", timeout_s=param("joystick_timeout_s"), default=0.0)
    joy_tool = In("1", timeout_s=param("joystick_timeout_s"), default=0.0)
    # pressures: the tuning row; safety_esl_ok: the watchdog's verdict; x2: end stops; rpm: the pump
    # flow of the boom rate's valve model; joy_boom and gamma_true: the report
    p1a = In("Pa", timeout_s=param("input_timeout_s"), required=False)
    p1b = In("Pa", timeout_s=param("input_timeout_s"), required=False)
    # the tilt's speed per opening at the measured supply (felfw.control.tilt_supply)
    ps = In("Pa", timeout_s=param("input_timeout_s"), required=False)
    p2a = In("Pa", timeout_s=param("input_timeout_s"), required=False)
    p2b = In("Pa", timeout_s=param("input_timeout_s"), required=False)
    joy_boom = In("1", required=False)
    gamma_true = In("rad", required=False)
    safety_esl_ok = In("bool", required=False)
    x2 = In("m", timeout_s=param("input_timeout_s"), required=False)
    rpm = In("rpm", timeout_s=param("rpm_timeout_s"), required=False)
    # the lift command the spool followed since the last tick: the boom rate's valve model
    u1 = In("1", timeout_s=param("input_timeout_s"), delay="previous", required=False)
    u2 = Out("1", plane="cmd", safe=0.0, description="tilt section command, normalised current")
    gamma_ref = Out("rad", description="ESL reference implement angle")

    # ------------------------------------------------------------------ build
    def configure(self):
        p = self.params
        cfg = self.ctx.machine
        dt = 1.0 / self.ctx.rate_hz
        model = LoaderModel.from_config(cfg)
        self.model = model
        self._p1a_span = tuple(b * 1e5 for b in cfg.sensors.cylinder_pressures.range_bar)  # Pa
        self.rows = machine_schedule(cfg, p.tuning_bound_deg, p.schedule_by_payload)
        self.row_kg, tuning = self.rows[-1]  # until a load is known: the full-scale row
        self.tuning = tuning
        self.hold_kg = math.nan
        tau = cfg.hydraulics.spool_time_constant_s
        valve = TiltValveMap(
            model.tilt.lever,
            p.valve.speed_in_m_per_s or tuning.speed_in * cfg.calibration.tilt_supply_to_a_gain,  # the dealer's flow gains
            p.valve.speed_out_m_per_s or tuning.speed_out * cfg.calibration.tilt_supply_to_b_gain,
            tilt_dead_zone(cfg),
            compensate_dead_zone=p.valve.dead_zone_compensation,
        )
        self.gains = self._row_gains(tuning)
        makers = {
            "p": lambda: PController(dt, self._law_gains("p")),
            "pi": lambda: PIController(dt, self._law_gains("pi")),
            "smc": lambda: SlidingModeController(dt, self._law_gains("smc")),
            "stsmc": lambda: SuperTwistingController(dt, self._law_gains("stsmc")),
            "adrc": lambda: ADRCController(dt, self._law_gains("adrc"), tau),
            "proposed": lambda: ProposedController(dt, self._law_gains("proposed"), tau),
        }
        s = p.schedule
        if p.controller == SCHEDULED:
            schedule = ModeSchedule(s.lowering, s.lifting, s.stationary, math.radians(s.on_rate_deg_s),
                                    math.radians(s.off_rate_deg_s), s.blend_s)
        else:
            schedule = ModeSchedule(p.controller, p.controller, p.controller, math.radians(s.on_rate_deg_s),
                                    math.radians(s.off_rate_deg_s), s.blend_s)
        laws = {n: makers[n]() for n in schedule.names()}
        ff = FlowRatioFeedForward(model.geometry, p.feedforward_gain) if p.feedforward else None
        hold = self._hold_band(p)
        try:
            self.esl = SelfLevelling(laws, schedule, valve, dt, feedforward=ff, joystick_deadband=p.joystick_deadband,
                                     hold_band=hold)
        except ValueError as exc:
            raise ConfigError(f"plugins.{self.name}.params: {exc}") from None
        self._discretise_rows(dt)
        self.stack = ValveStack.from_section(cfg.section_dict("hydraulics"))
        self.metering = LiftMetering.from_stack(self.stack, model.lift).calibrated(cfg.calibration)
        self.boom_rate = self._boom_rate(p.boom_rate_k1 or tuning.limits["boom_rate_k1"], dt)
        self.damping = OilSpringDamping(p.boom_damping_gain, p.boom_damping_lag_s, dt, model.boom_range) \
            if p.boom_damping_gain else None
        self.valve = valve
        self.tilt_supply = TiltSupplySpeed(self.stack.tilt_calibrated(cfg.calibration), model.tilt.area_a,
                                           model.tilt.area_b, (valve.speed_in, valve.speed_out), dt) if p.valve.supply_scaling else None
        self.end_stop = EndStopGuard(model.tilt, tuple(cfg.hydraulics.dead_zone_normalised_current),
                                     math.radians(p.end_stop_margin_deg), math.radians(p.end_stop_clearance_deg))

    def _discretise_rows(self, dt: float) -> None:
        """Every tuning row's observers discretised now: felfw.control.discrete keeps the maps, so
        the row the engage tick picks (_pick_row) costs no scipy expm there (0.1-20 ms: an overrun)."""
        for _, tuning in self.rows:
            for law, gains in self._row_gains(tuning).items():
                if law in self.esl.laws:
                    ExtendedStateObserver(gains.observer_bandwidth, dt)
            if self.params.boom_rate_k1 is None:
                HighGainObserver(tuning.limits["boom_rate_k1"], dt)

    def _law_gains(self, name: str):
        """The gains law `name` runs with: the params' (rad where the param says deg); the
        proposed law's and ADRC's from self.gains (the tuning row, the configured values winning)."""
        p = self.params
        if name == "p":
            return PGains(p.p.kp)
        if name == "pi":
            return PIGains(p.pi.kp, p.pi.ki, p.pi.tracking_time_s)
        if name == "smc":
            return SMCGains(p.smc.k, p.smc.rho, math.radians(p.smc.width_deg))
        if name == "stsmc":
            return STSMCGains(p.stsmc.lipschitz, tracking_time_s=p.stsmc.tracking_time_s)
        return self.gains[name]

    @staticmethod
    def _hold_band(p) -> tuple[float, float] | None:
        """(enter, exit) of the standstill hold, rad; None: no hold."""
        return tuple(math.radians(v) for v in p.hold_band_deg) if p.hold_band_deg is not None else None

    def _retune_laws(self) -> None:
        """Every running law to the gains of the params and the row; their states are kept."""
        for law in self.esl.laws.values():
            law.retune(self._law_gains(law.name))

    def on_params(self, params):
        """The LIVE params from the next tick, without a reset: the laws keep their integrators
        and observers, the supervisor its reference and mode (the others are refused while
        running, felfw.config.changes)."""
        self.params = params
        esl = self.esl
        esl.deadband = params.joystick_deadband
        # the dry configure checked the band (0 < enter < exit); a hold under way is judged on the new one next tick
        esl.hold_band = self._hold_band(params)
        if not params.feedforward:
            esl.feedforward = None
        elif esl.feedforward is None:
            esl.feedforward = FlowRatioFeedForward(self.model.geometry, params.feedforward_gain)
        else:
            esl.feedforward.gain = params.feedforward_gain  # the range is the params' (0..1.5)
        s = params.schedule  # the motion state and a blend under way carry on under the new thresholds
        esl.schedule.on_rate = esl.detector.on_rate = math.radians(s.on_rate_deg_s)
        esl.schedule.off_rate = esl.detector.off_rate = math.radians(s.off_rate_deg_s)
        esl.schedule.blend_s = s.blend_s
        self.gains = self._row_gains(self.tuning)
        self._retune_laws()
        # the dry configure of the change built a guard with these (its range check passed)
        self.end_stop.margin = math.radians(params.end_stop_margin_deg)
        self.end_stop.clearance = math.radians(params.end_stop_clearance_deg)

    def _boom_rate(self, k1: float, dt: float) -> ValveFlowBoomRate:
        # the oil spring of chamber a (3.5) and a lead of the tilt's own lag: its spool, and the tick
        # before the plant reads u2, on the lift spool's path; along the rate's slope, the tilt's
        # answer lag with the fork on its oil spring (felfw.control.boom_rate)
        lift = self.model.lift
        return ValveFlowBoomRate(self.metering, lift.lever, k1, dt, self.model.boom_range,
                                 volume_a=lift.volume_a,
                                 lead_s=self.metering.spool_time_constant + dt,
                                 accel_lead_s=self.params.boom_rate_accel_lead_s)

    def _row_gains(self, tuning: TuningResult) -> dict[str, ProposedGains | ADRCGains]:
        """The gains of the laws a tuning row tunes ("proposed", "adrc": what self.gains holds),
        the configured values winning."""
        tp, pp, pa = tuning.parameters, self.params.proposed, self.params.adrc
        proposed = ProposedGains(
            k=pp.k if pp.k is not None else tp.k,
            observer_bandwidth=pp.observer_bandwidth if pp.observer_bandwidth is not None else tp.observer_bandwidth,
            rho=pp.rho if pp.rho is not None else tp.rho,
            relay_width=math.radians(pp.relay_width_deg) if pp.relay_width_deg is not None else tp.relay_width,
        )
        adrc = ADRCGains(pa.kp if pa.kp is not None else tp.k,
                         pa.observer_bandwidth if pa.observer_bandwidth is not None else tp.observer_bandwidth)
        return {"proposed": proposed, "adrc": adrc}

    def effective(self):
        """The valve map and the gains of every tuning row as ESL runs them (configured values
        win); units as the params': 1/s, rad/s, deg where the key says, m/s per unit opening."""
        rows = []
        for kg, tuning in self.rows:
            gains = self._row_gains(tuning)
            proposed, adrc = gains["proposed"], gains["adrc"]
            p = self.params
            rows.append({
                "payload_max_kg": kg,
                "proposed": {"k": proposed.k, "observer_bandwidth": proposed.observer_bandwidth, "rho": proposed.rho,
                             "relay_width_deg": math.degrees(proposed.relay_width)},
                "adrc": {"kp": adrc.kp, "observer_bandwidth": adrc.observer_bandwidth},
                "boom_rate_k1": p.boom_rate_k1 or tuning.limits["boom_rate_k1"],
                "guaranteed_bound_deg": math.degrees(tuning.guaranteed["lowering"].bound + tuning.noise_band),
                "feasible": tuning.feasible,
            })
        valve = self.esl.valve  # one map for every row: the full-scale row's (configure)
        return {"valve": {"speed_in_m_per_s": valve.speed_in, "speed_out_m_per_s": valve.speed_out},
                "tuning_rows": rows}

    def _pick_row(self, t: float) -> None:
        """At engage: the lightest row whose payload range covers what the lift holds now."""
        p, fs = self.params, self.model.full_scale_kg
        kg = fs
        if p.schedule_by_payload and self.p1a.fresh and self.p1b.fresh:
            self.hold_kg = hold_payload(self.model, self.theta1.value, self.theta2.value, self.p1a.value, self.p1b.value)
            kg = self.hold_kg + p.payload_margin * fs
        row_kg, tuning = next((r for r in self.rows if r[0] >= kg - 1e-9), self.rows[-1])
        if tuning is self.tuning:
            return
        self.row_kg, self.tuning = row_kg, tuning
        self.gains = self._row_gains(tuning)
        self._retune_laws()
        if p.boom_rate_k1 is None:
            self.boom_rate = self._boom_rate(tuning.limits["boom_rate_k1"], self.boom_rate.dt)
        self.theta1_dot = 0.0  # rad/s, the estimate ESL uses (flow limitation reads it too)

    def activate(self):
        self.esl.engaged = False
        self.esl.faulted = False
        self.theta1_dot = 0.0  # until the inputs are fresh: a sensor late at boot must not crash the steady-error tracking
        self.tracker = SteadyErrorTracker(settle_s=self.params.report_settle_s)
        self.switches = 0
        self._active = self.esl.active
        self.esl.nonfinite_demand = False
        self._fault = ""  # the code of the fault this plugin raised and has not cleared ("": none)
        self._unsafe = False  # the watchdog dropped safety_esl_ok: ESL off until it is back and re-engaged

    # ------------------------------------------------------------------ run
    # One method, no helpers of its own: each Python call and attribute chain of the tick costs
    # its cache misses in the 100 Hz firmware, where 10 ms between ticks evict them (issue 17).
    def update(self, t, dt):
        p = self.params
        esl = self.esl
        enabled = self.esl_enable.value > 0.5  # a stale switch is its default: off
        joy = self.joy_tool.value  # a stale joystick: neutral
        theta1, theta2 = self.theta1, self.theta2
        inputs_ok = self.gamma.fresh and theta1.fresh and theta2.fresh
        tilt_supply = self.tilt_supply
        if tilt_supply is not None:
            ps, p2a, p2b = self.ps, self.p2a, self.p2b
            if ps.fresh and p2a.fresh and p2b.fresh:
                self.valve.scale_in, self.valve.scale_out = tilt_supply.update(ps.value, p2a.value, p2b.value)
            else:  # a pressure the scale cannot trust: the tuned speeds, never a scale left from before the fault
                tilt_supply.reset()
                self.valve.scale_in = self.valve.scale_out = 1.0
        damping_rate = 0.0
        boom_rate = self.boom_rate
        if inputs_ok:
            # the boom rate's valve model: the lift command, p1a, the pump flow; None (inf) where not known
            u1 = p1a = None
            q_pump = math.inf
            if p.boom_rate_from_valve and self.u1.fresh:
                u1 = self.u1.value
                # a reading beyond the transducer's span is not a pressure (an open or shorted wire, until
                # the watchdog drops the sensor): its step would reach the tilt through dp1a/dt (eq. 3.5, D1)
                lo, hi = self._p1a_span
                port = self.p1a
                p1a = port.value if port.fresh and lo <= port.value <= hi else None
                rpm = self.rpm.value if self.rpm.fresh else None
                if rpm and rpm > 0:
                    q_pump = self.stack.pump_flow(rpm)
            self.theta1_dot = boom_rate.update(theta1.value, u1, p1a, q_pump)
            if self.damping is not None:
                damping_rate = self.damping.update(theta1.value, boom_rate.spring_rate)
        else:
            boom_rate.reset()
            if self.damping is not None:
                self.damping.reset()
        safe = flag_up(self.safety_esl_ok)
        if not safe or self._unsafe:
            if not self._unsafe and (esl.engaged or enabled):
                esl.fault()  # off now, tilt neutral; the driver's tilt joystick still passes
            self._unsafe = not (safe and not enabled)  # back: healthy again and the switch off
            u2 = lever_position(joy)  # not finite: neutral, as SelfLevelling.step has it
        elif enabled and not inputs_ok:
            if not esl.faulted:
                esl.fault()
                self.ctx.fault("esl.input", "gamma, theta1 or theta2 invalid or stale: tilt neutral, "
                                            "ESL off until re-engaged")
                self._fault = "esl.input"
            u2 = 0.0
        elif not inputs_ok:
            u2 = lever_position(joy)  # ESL off: the driver's tilt joystick, as manual control
        else:
            if self._fault and not enabled:
                self.ctx.clear_fault(self._fault)
                self._fault = ""
            if enabled and not esl.engaged and not esl.faulted:
                self._pick_row(t)  # may build a new boom rate: its driving flag from self.boom_rate
            # positional (lift_driven, damping_rate): a keyword call takes CPython's slow path
            u2 = esl.step(self.gamma.value, theta1.value, theta2.value, self.theta1_dot, enabled, joy,
                          self.boom_rate.driving, damping_rate)
            if esl.engaged:
                if p.end_stop_guard and not esl.overriding:  # ESL's own command: never into a stop
                    x2 = self.x2.value if self.x2.fresh else None
                    u2 = self.end_stop.limit(u2, theta2.value, x2)
            elif enabled and esl.nonfinite_demand and not self._fault:  # step faulted this tick: u2 is 0
                self._demand_fault(damping_rate)
        self.u2.set(u2, t)
        engaged = esl.engaged
        if engaged:
            self.gamma_ref.set(esl.gamma_ref, t)
        else:
            self.gamma_ref.invalidate(t)
        if esl.active != self._active:
            self.switches += 1
            self._active = esl.active
        # the report's steady error
        joy_boom = self.joy_boom
        if joy_boom.fresh:
            source = self.gamma_true if self.gamma_true.fresh else self.gamma
            err = source.value - esl.gamma_ref if engaged else math.nan
            # the end-stop guard holding the tool short of its stop: no law can level there
            tool_free = not (p.end_stop_guard and self.end_stop.scale < 1.0)
            self.tracker.update(t, joy_boom.value, err, engaged and not esl.overriding, self.theta1_dot, tool_free)

    def _demand_fault(self, damping_rate: float) -> None:
        """ESL's step found its demand not finite and faulted (tilt neutral): the fault, naming
        what was not finite. Called on that tick only (the tick's own path has no helpers)."""
        values = (("gamma", self.gamma.value), ("theta1", self.theta1.value), ("theta2", self.theta2.value),
                  ("the boom rate estimate theta1_dot", self.theta1_dot), ("the boom damping's tilt rate", damping_rate))
        bad = [f"{name} = {v!r}" for name, v in values if not math.isfinite(v)]
        what = ", ".join(bad) if bad else "the inputs finite: a law's state or the valve map's rate gains"
        self.ctx.fault("esl.demand", f"ESL's tilt rate demand not finite ({what}): tilt neutral, "
                                     "ESL off until re-engaged")
        self._fault = "esl.demand"

    def deactivate(self):
        self.u2.value = 0.0

    def report(self):
        tuning = self.tuning
        return {
            "controller": self.params.controller,
            "steady_error_deg": self.tracker.report_deg(),
            "error_source": "gamma_true" if self.gamma_true.connected else "gamma",
            "mode_switches": self.switches,
            "feedforward": self.params.feedforward,
            "proposed": {"k": self.gains["proposed"].k, "observer_bandwidth": self.gains["proposed"].observer_bandwidth,
                         "rho": self.gains["proposed"].rho,
                         "relay_width_deg": round(math.degrees(self.gains["proposed"].relay_width), 4)},
            "tuning_bound_deg": round(math.degrees(tuning.guaranteed["lowering"].bound + tuning.noise_band), 4),
            "tuning_row_payload_max_kg": self.row_kg,
            "hold_payload_kg": None if self.hold_kg != self.hold_kg else round(self.hold_kg, 1),
        }


__all__ = ["EslGamma", "EslController", "CONTROLLER_NAMES", "machine_schedule"]
