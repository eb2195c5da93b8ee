"""safety.flow_limit: the driver's boom lever to the lift section, reduced when the pump cannot
feed the lift and self-levelling at once (thesis 4.2, issue 8). A thin wrapper around
felfw.safety.flow_limit.FlowRatioLimiter; docs/safety.md has the design.

It replaces `core.manual` (boom) in the standard firmware: u1 = joy_boom while the flow is
enough or ESL is off, a stale joystick gives neutral. It reads what ESL publishes (gamma_ref is
valid while ESL is engaged, u2 shows whether the tilt is at full opening) and, when an engine
speed is on the bus, rpm to release the limit when the driver raises it.
"""

from __future__ import annotations

import math

from pydantic import ConfigDict, Field

from felfw.live import LIVE
from felfw.control.lift_metering import LiftMetering
from felfw.control.operating_point import ValveStack
from felfw.control.valve import lever_position
from felfw.control.valve_flow_calibration import tilt_dead_zone
from felfw.model import LoaderModel
from felfw.plugin import Phase, Plugin, PluginParams
from felfw.safety.flow_limit import BoomLoad, FlowLimitSettings, FlowRatioLimiter, PumpSupply
from felfw.safety.soft_end_stop import SoftEndStop
from felfw.ports import In, Out, param

PRESSURES = ("ps", "p1a", "p1b", "p2a", "p2b")  # the supply and the chambers: is the compensator's margin held?


class FlowLimit(Plugin):
    class Params(PluginParams, FlowLimitSettings):
        """The limiter's settings (felfw.safety.flow_limit.FlowLimitSettings, names and units as
        there) and the plugin's own below."""

        model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)

        mitigation: bool = Field(True, description="false: pass the boom lever through, only measure the flow ratios")
        predict: bool = Field(True, description="with rpm on the bus: cap the boom where the pump (config) feeds lift "
                                                 "and levelling tilt together, before a shortage shows")
        joystick_timeout_s: float = Field(0.1, gt=0, le=2, description="older joystick samples mean neutral [s]")
        input_timeout_s: float = Field(0.05, gt=0, le=2, description="older angle / ESL samples are not used [s]")
        rpm_timeout_s: float = Field(0.5, gt=0, le=10, description="older rpm samples mean the rpm is unknown [s]")
        # end-position damping (felfw.safety.soft_end_stop, docs/esl.md "Soft end stops"): at full
        # speed (RL-60 ~10 deg/s) the ramp's time constant band / v0 is ~0.8 s, twice the period of
        # the boom's oil-spring mode with a full load (~2.5 Hz), so slowing down does not ring it;
        # the creep is beyond the lift dead zone's spread (+-0.05, sim/spreads.yaml), so every
        # machine reaches its stop, at ~1/10 of full speed
        soft_stop: bool = Field(True, description="slow the lift command over the last soft_stop_band_deg "
                                                  "before the boom's end stops")
        soft_stop_band_deg: float = Field(8.0, gt=0, le=20, description="the lift opening falls linearly over "
                                          "this distance to the boom's end stop [deg]")
        soft_stop_creep: float = Field(0.06, ge=0, lt=1, description="the opening beyond the dead zone left at the "
                                       "stop, so the boom still reaches it (normalised current)")
        # LIVE (as the limiter's settings marked so): taken next tick, the level kept (on_params)
        starved_margin: float = Field(0.6, ge=0, le=1, description="supply margin over the highest filling "
                                      "chamber below this fraction of the inlet compensator's margin: starved (0 = off)",
                                      json_schema_extra=LIVE)
        tool_deadband: float = Field(0.05, ge=0, lt=1, description="tilt joystick beyond this overrides ESL",
                                     json_schema_extra=LIVE)

    phase = Phase.UPDATE
    joy_boom = In("1", timeout_s=param("joystick_timeout_s"), default=0.0)  # stale: neutral
    theta1 = In("rad", timeout_s=param("input_timeout_s"))
    theta2 = In("rad", timeout_s=param("input_timeout_s"))
    # what ESL publishes (gamma_ref is valid while it is engaged), the driver's tilt lever, the engine
    gamma = In("rad", timeout_s=param("input_timeout_s"), required=False)
    gamma_ref = In("rad", timeout_s=param("input_timeout_s"), required=False)
    u2 = In("1", timeout_s=param("input_timeout_s"), required=False, default=0.0)
    joy_tool = In("1", timeout_s=param("joystick_timeout_s"), required=False)
    rpm = In("rpm", timeout_s=param("rpm_timeout_s"), required=False)
    ps = In("Pa", timeout_s=param("input_timeout_s"), required=False)
    p1a = In("Pa", timeout_s=param("input_timeout_s"), required=False)
    p1b = In("Pa", timeout_s=param("input_timeout_s"), required=False)
    p2a = In("Pa", timeout_s=param("input_timeout_s"), required=False)
    p2b = In("Pa", timeout_s=param("input_timeout_s"), required=False)
    u1 = Out("1", plane="cmd", safe=0.0, description="lift section command, normalised current")
    r_ref = Out("1", description="required tilt/lift flow ratio (eq. 4.4)")
    r_act = Out("1", description="actual flow ratio from the cylinder velocities (eq. 4.5)")
    r_difference = Out("1", description="1 - r_act / r_ref")
    # two flags, because an rpm rise releases only the first: the pump's shortage is the engine's,
    # the tilt's capacity is the machine's
    flow_limited = Out("1", description="1 while the pump's shortage (level or catch-up) holds the boom lever back")
    follow_capped = Out("1", description="1 while the follow cap (the tilt valve's capacity) holds the boom lever back")

    @staticmethod
    def _supply(cfg, lift) -> PumpSupply:
        stack = ValveStack.from_section(cfg.section_dict("hydraulics"))
        return PumpSupply(stack.tilt_calibrated(cfg.calibration), LiftMetering.from_stack(stack, lift).calibrated(cfg.calibration))

    @staticmethod
    def _settings(p) -> FlowLimitSettings:
        return FlowLimitSettings.model_validate(p.model_dump(include=set(FlowLimitSettings.model_fields)))

    def _margin_low(self, p) -> float:
        """Pa: the supply margin below which the tilt counts as starved."""
        return p.starved_margin * self.ctx.machine.hydraulics.inlet_compensator_margin_bar * 1e5

    def on_params(self, params):
        """The LIVE params from the next tick; the level and the motion are kept (the others are
        refused while running, felfw.config.changes)."""
        self.limiter.retune(self._settings(params), self._margin_low(params))
        self.params = params

    def configure(self):
        p, cfg = self.params, self.ctx.machine
        settings = self._settings(p)
        try:
            model = LoaderModel.from_config(cfg)
            geometry = model.geometry
            lift_dead_zone = tuple(cfg.hydraulics.dead_zone_normalised_current)
            self.limiter = FlowRatioLimiter(geometry, 1.0 / self.ctx.rate_hz, lift_dead_zone, settings, p.mitigation,
                                            self._margin_low(p),
                                            supply=self._supply(cfg, geometry.lift) if p.predict else None,
                                            load=BoomLoad(model, cfg.full_scale_kg), tilt_dead_zone=tilt_dead_zone(cfg))
            self.soft_stop = SoftEndStop(geometry.lift, lift_dead_zone, math.radians(p.soft_stop_band_deg), p.soft_stop_creep) if p.soft_stop else None
        except ValueError as exc:
            from felfw.errors import ConfigError

            raise ConfigError(f"plugins.{self.name}.params: {exc}") from None
        self.pressures = tuple(self.io[n] for n in PRESSURES)

    def activate(self):
        self.limiter.reset()
        self.limited_ticks = 0
        self.follow_ticks = 0
        self.short_ticks = 0
        self.max_difference = math.nan

    def update(self, t, dt):
        p, lim = self.params, self.limiter
        th1, th2 = self.theta1, self.theta2
        angles = th1.fresh and th2.fresh
        engaged = self.gamma_ref.fresh
        error = (self.gamma.value - self.gamma_ref.value) if engaged and self.gamma.fresh else math.nan
        # the tilt lever as ESL reads it (not finite: centred), so a lever ESL ignores cannot turn
        # the limitation off while ESL levels
        overriding = self.joy_tool.fresh and abs(lever_position(self.joy_tool.value)) > p.tool_deadband
        rpm = self.rpm.value if self.rpm.fresh else None
        ps, p1a, p1b, p2a, p2b = self.pressures  # unrolled: this runs every tick
        pressures = (ps.value, p1a.value, p1b.value, p2a.value, p2b.value) \
            if ps.fresh and p1a.fresh and p1b.fresh and p2a.fresh and p2b.fresh else None
        # FlowRatioLimiter.step's arguments in their order (no keyword call on the tick)
        u1 = lim.step(t, self.joy_boom.value, th1.value if angles else None, th2.value if angles else None,
                      engaged, overriding, self.u2.value, error, rpm, pressures)
        if self.soft_stop is not None and th1.fresh:  # last: it only lowers |u1|, whatever the limiter gave
            u1 = self.soft_stop.limit(u1, th1.value)
        self.u1.set(u1, t)
        if lim.r_difference == lim.r_difference:  # the three ratios are judged together (NaN together)
            self.r_ref.set(lim.r_ref, t)
            self.r_act.set(lim.r_act, t)
            self.r_difference.set(lim.r_difference, t)
        elif lim.r_ref != lim.r_ref and lim.r_act != lim.r_act:  # not judged (a slow boom): none
            self.r_ref.invalidate(t)
            self.r_act.invalidate(t)
            self.r_difference.invalidate(t)
        else:
            for sig, v in ((self.r_ref, lim.r_ref), (self.r_act, lim.r_act), (self.r_difference, lim.r_difference)):
                if v == v:
                    sig.set(v, t)
                else:
                    sig.invalidate(t)
        short, follow = lim.limits() if p.mitigation else (False, False)
        self.flow_limited.set(1.0 if short else 0.0, t)
        self.follow_capped.set(1.0 if follow else 0.0, t)
        self.limited_ticks += short or follow
        self.follow_ticks += follow
        if lim.judged:
            self.short_ticks += lim.r_difference > lim.s.short_on
            if not self.max_difference >= lim.r_difference:
                self.max_difference = lim.r_difference

    def deactivate(self):
        self.u1.value = 0.0

    def report(self):
        lim = self.limiter
        sat = lim.saturation_level
        return {
            "mitigation": self.params.mitigation,
            "saturation_level": None if sat is None or not self.params.mitigation else round(sat, 4),
            "finds": lim.finds,
            "predictions": lim.predictions,
            "follow_caps": lim.follow_caps,
            "releases": lim.releases,
            "limited_s": round(self.limited_ticks / self.ctx.rate_hz, 3),
            "follow_capped_s": round(self.follow_ticks / self.ctx.rate_hz, 3),
            "flow_short_s": round(self.short_ticks / self.ctx.rate_hz, 3),
            "max_r_difference": None if self.max_difference != self.max_difference else round(self.max_difference, 4),
        }
