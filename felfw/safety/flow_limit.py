"""Flow limitation (thesis 4.2, issue 8): when the pump cannot feed the lift and the tilt
sections at once, the driver's boom command is reduced until self-levelling keeps up. No I/O.

Every tick, from the joint angles (rad):

- the cylinder positions x1, x2 through h1, h2 (felfw.model) and their velocities from
  high-gain observers (eq. 6.2-6.3, k1 = 9 1/s, k2 = k1^2/4 = 20.25 1/s^2 as in 6.2);
- r_ref (eq. 4.4): the tilt inflow per lift inflow that self-levelling needs at this pose,
  from the levers of h1, h2 as the ESL feed-forward takes it (LoaderGeometry.flow_ratio_at and
  lifting_flow_ratio_at, FlowRatioFeedForward.flows' ratio: lowering fills the lift's rod side
  and the tilt's rod side, lifting the two piston sides);
- r_act (eq. 4.5): the same ratio from the estimated velocities, (A2f x2') / (A1f x1') with the
  filling chambers' areas. It equals r_ref exactly when dtheta2 = -dtheta1 (the thesis prints
  a minus sign in 4.5 that belongs to its own sign of x2; with h1, h2 of loaders.md both
  cylinders retract while lowering with ESL, so the quotient is positive);
- r_difference = 1 - r_act / r_ref: 0 while the tilt keeps up, 1 when it stands still.

The mitigation acts on a *level*: the largest boom command magnitude passed to the lift
section in the current motion (1 = no limit).

1. Detect (thesis): the ratio is judged only while ESL is engaged and not overridden, the boom
   moves in the commanded direction faster than min_boom_rate (r_act divides by x1') and the
   tilt command is at full opening in the levelling direction (the tilt is asking for all it
   can get: a lagging but unsaturated law is the law's business, not a flow shortage).
   r_difference above short_on, or an ESL lag above lag_on (a small deficit integrates into
   the lag), for confirm_s starts a reduction.
2. Reduce (thesis): level' = -gain x r_difference, from the command the boom gets now, until
   r_difference falls below short_off (or the tilt leaves full opening). The level at that
   maximum reduction, less `headroom` of its opening, is the saturation level found
   (`saturation_level`, signed as u1; the settling below lowers it further).
3. Settle: while limited, with the boom moving, the flow still limits ESL at this level when
   the tilt command exceeds tilt_high in the levelling direction (it asks for nearly all it
   can get), or when the supply pressure sits less than margin_low above the highest
   filling-chamber pressure (the pump no longer holds the inlet compensator's margin: the
   tilt is starved, its flow is the pump's leftover whatever its opening, and ESL has no
   authority until the margin is back; it overshoots the moment it is). The level's opening
   then decays at settle_rate x the larger excess (0 at the threshold, 1 at full opening or
   no margin): smooth, and only as long as the excess lasts, so the only resting state leaves
   the tilt headroom and the compensator its margin.
4. Catch up (beyond the thesis): while limited, the bucket has fallen behind by `lag` (rad,
   gamma - gamma_ref in the direction the boom moves it). The opening beyond the dead zone is
   scaled by c = clip(1 - (lag - catchup_start) / catchup_span, 0, 1), falling at most
   catchup_attack and rising at most catchup_release per second (both smooth): ESL gets the flow to recover what it lost while
   the shortage was being detected, and the boom speeds up again gradually.
5. Release (beyond the thesis): the pump is fixed-displacement, so the flow available scales
   with the engine rpm. An rpm rise of rpm_rise over the rpm at the find releases the level
   (it rises at release_rate, no step in u1); if the new flow is still short, steps 1-3 find
   the new level. An rpm fall scales the level's opening down with the pump flow at once
   (the lift section is pressure-compensated: its flow is proportional to its opening).
   A pressure signal cannot show surplus flow (an open-centre compensator bypasses it at the
   same margin), so without rpm the level holds for the rest of the motion.
6. Predict (beyond the thesis, with rpm and a PumpSupply): before any shortage shows, the level
   is capped where the pump feeds the lift plus the levelling tilt (4.4; a pulling load drains
   faster than the supply fills it, so the boom's speed comes from the meter-out orifice at the
   low-passed piston pressure: _supply_cap). The cap only lowers the level, like 1.-3.
7. Follow (beyond the thesis, with a PumpSupply): the tilt section, fully open, passes a fixed
   flow (the compensator's margin across its orifice, 3.1), so the boom is also capped where
   that flow is what levelling needs at the boom's speed (_follow_cap). A pulling load's burst
   overshoots the predicted speed while it accelerates (the drain, not the supply, sets it), so
   `follow_margin` of the tilt's flow is kept free in proportion to the load on the boom (from
   the lift's holding pressure, BoomLoad: none up to follow_load_from of full scale, all of it at
   full scale): an empty or light load is not slowed. With the pressures on the bus the tilt's flow at full opening is
   also taken no higher than the supply can push against the tilt's measured force with the
   compensator at relief (tilt_force_limit; PumpSupply.tilt_force_limited_flow, 3.1-3.4 with the
   cylinder's force balance): curling a full bucket, the tilt's load pressure nears relief and its
   flow falls whatever its opening. The force is p2a A2a - p2b A2b low-passed quickly up and slowly
   down. This is the tilt valve's capacity, a limit of the machine and not of the pump's flow:
   it has its own state (`follow`, not the level: no saturation level, no rpm release) and its
   own flag (follow_limiting beside short_limiting), so the release after an rpm rise is judged
   on the pump's shortage alone. It only lowers within a motion.

8. Re-find after a release (beyond the thesis, with a PumpSupply): within one rpm the limiter
   cannot tell whose a lost supply margin is, and it keeps what it settles in the level, which an
   rpm rise gives back (5.). Once an rpm rise has released the level in the motion, a lost margin
   takes the level back only when it is the pump's: the supply below relief (at relief the relief
   valve dumps what the sections do not take, so the pump is not short: the margin is lost to the
   tilt's load pressure, its meter-in drop relief - p2a below the compensator's, 3.1) with the tilt
   spool open (modelled from u2 at the spool's time constant against the tilt's dead zone: a
   closed tilt holds its load pressure trapped while the load sensing drops the supply to the
   lift's, no reading of the pump at all) for confirm_s. Any other lost margin is the tilt's
   following, not the pump's flow, and settles the follow cap (7.) from where the boom is held,
   at the rate and by the excess the level would have: the boom is slowed as before the change,
   under the follow cap's flag. The ratio test and the supply cap find a remaining shortage of
   the pump at the new rpm as before.

No limit cycle: the level only moves down on a measured shortage (1.-3.: the tilt fully open
and falling short, asking for more than tilt_high, or starved of the compensator's margin) and
only moves up on an exogenous rpm rise, once per rise. Settled, the tilt has headroom and the
supply its margin, r_difference stays near 0 and nothing re-triggers; there is no probing
upward that would find the boundary again and again. The catch-up factor is a monotone
function of the error with a rate-limited rise: a first-order loop slowed below the valve and
boom lags. The level is forgotten when the boom command rests for rest_s, on a reversal, or
when ESL disengages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field, model_validator

from felfw.live import LIVE
from felfw.control.differentiators import HighGainObserver
from felfw.control.lift_metering import LiftMetering
from felfw.control.operating_point import Metering, ValveStack, section_point
from felfw.control.valve import lever_position
from felfw.model.dynamics import gravity_components
from felfw.model.geometry import LoaderGeometry

DEG = math.pi / 180.0
RELIEF_SLACK = 1.1  # a chamber pressure above relief by more than this factor is a sensor fault, not the oil


class FlowLimitSettings(BaseModel):
    """The limiter's settings, in the units their names or descriptions say; `safety.flow_limit`'s
    params are these (plus the plugin's own), so each has one name, one default and one range.
    The angles are set in degrees and read in radians through the properties below."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # LIVE: FlowRatioLimiter.retune takes it while running (the level and the estimates kept);
    # differentiator_k1 builds the velocity observers and is taken at start
    gain: float = Field(1.0, gt=0, le=20, description="level reduction per second per unit r_difference "
                        "(thesis: \"a constant\") [1/s]", json_schema_extra=LIVE)
    short_on: float = Field(0.3, gt=0, le=1, description="r_difference that starts a reduction", json_schema_extra=LIVE)
    short_off: float = Field(0.1, gt=0, le=1, description="r_difference below which the reduction stops: "
                             "the level is found", json_schema_extra=LIVE)
    lag_on_deg: float = Field(1.0, gt=0, le=20, description="ESL lag with the tilt fully open that counts as a "
                              "shortage too [deg]", json_schema_extra=LIVE)
    confirm_s: float = Field(0.1, ge=0, le=5, description="a shortage must last this long (an ESL transient at "
                             "full opening is shorter) [s]", json_schema_extra=LIVE)
    min_boom_rate_deg_s: float = Field(2.0, gt=0, le=30, description="slower booms are not judged (r_act "
                                       "divides by x1') [deg/s]", json_schema_extra=LIVE)
    tilt_open: float = Field(0.95, gt=0, le=1, description="|u2| from which the tilt section counts as fully open",
                             json_schema_extra=LIVE)
    tilt_high: float = Field(0.85, gt=0, lt=1, description="|u2| a limited level settles below: the tilt keeps "
                             "this headroom", json_schema_extra=LIVE)
    headroom: float = Field(0.1, ge=0, lt=1, description="fraction of the lift opening taken off the level found",
                            json_schema_extra=LIVE)
    floor_opening: float = Field(0.05, ge=0, lt=1, description="smallest lift opening beyond the dead zone a "
                                 "reduction leaves (the boom still moves)", json_schema_extra=LIVE)
    catchup_start_deg: float = Field(0.25, ge=0, le=10, description="ESL lag from which the boom is slowed for "
                                     "ESL to catch up [deg]", json_schema_extra=LIVE)
    catchup_span_deg: float = Field(2.5, gt=0, le=20, description="lag over which the boom's opening goes from "
                                    "the level to 0 [deg]", json_schema_extra=LIVE)
    catchup_attack: float = Field(5.0, gt=0, le=100, description="fastest fall of the catch-up factor (the boom "
                                  "is slowed, not stopped dead) [1/s]", json_schema_extra=LIVE)
    catchup_release: float = Field(2.0, gt=0, le=50, description="fastest rise of the catch-up factor [1/s]",
                                   json_schema_extra=LIVE)
    settle_rate: float = Field(3.0, gt=0, le=20, description="decay of the level's opening at full excess (tilt "
                               "fully open, no margin) [1/s]", json_schema_extra=LIVE)
    release_rate: float = Field(1.0, gt=0, le=50, description="fastest rise of the level when flow returns [1/s]",
                                json_schema_extra=LIVE)
    rpm_rise: float = Field(0.05, gt=0, le=1, description="relative rpm rise over the rpm at the find that "
                            "releases the level", json_schema_extra=LIVE)
    rest_s: float = Field(0.5, gt=0, le=60, description="a boom command at rest this long ends the motion [s]",
                          json_schema_extra=LIVE)
    lever_deadband: float = Field(0.05, ge=0, lt=0.5, description="boom command magnitude that counts as a motion",
                                  json_schema_extra=LIVE)
    differentiator_k1: float = Field(9.0, gt=0, le=200, description="HGO gain of the cylinder velocity "
                                     "estimates (6.2) [1/s]")
    # the holding pressure sets how fast a pulling load drains; a braking spike should not
    drain_tau_s: float = Field(0.5, gt=0, le=10, description="low-pass of the lift chamber pressures the "
                               "supply estimate reads [s]", json_schema_extra=LIVE)
    # off by default: on the 50-machine fleets it never bound before the ratio test and the settling
    # did (docs/simulator.md), while a tilt transducer stuck out of range (fault-p2b-out-of-range:
    # 440 bar, still valid until the watchdog's verdict) made it slow every lowering
    tilt_force_limit: bool = Field(False, description="the supply cap also keeps the boom where the tilt, against "
                                   "its measured force and the supply at relief, follows (3.1-3.4)")
    # the follow cap (7.) sets the boom where the tilt, fully open, passes what levelling needs at the
    # predicted speed: a full load's burst overshoots that speed while it accelerates and, when the
    # cap then cuts the lift, decelerates with the tilt's filling chamber at relief. The overshoot
    # is a heavy load's, so the margin grows with the load on the boom (its holding pressure):
    # none up to follow_load_from of full scale (0: the bare cap). 0.65 and 0.2 from the 10-machine
    # sweep of docs/safety.md ("The follow margin"): the smallest margin whose fleet peak p95 stays
    # under 2 deg with room on both loaders, the RL-60's half load taking a part
    follow_margin: float = Field(0.65, ge=0, lt=1, description="fraction of the tilt's full-opening flow the "
                                 "follow cap keeps free with a full-scale load on the boom (linearly less "
                                 "down to none at follow_load_from)", json_schema_extra=LIVE)
    follow_load_from: float = Field(0.2, ge=0, lt=1, description="load on the boom, as a fraction of full "
                                    "scale from the lift's holding pressure, up to which the follow cap keeps "
                                    "no margin", json_schema_extra=LIVE)
    # the tilt's load pressure rises within the first tenths of a burst: follow a rise at once,
    # a fall slowly (the cap errs towards the tilt's force limit, never past it)
    tilt_force_rise_s: float = Field(0.03, gt=0, le=10, description="low-pass of a rising tilt force the "
                                     "force-limited tilt flow reads [s]")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.short_off < self.short_on:
            raise ValueError(f"short_off = {self.short_off:g} must be below short_on = {self.short_on:g}")
        if not self.tilt_high < self.tilt_open:
            raise ValueError(f"tilt_high = {self.tilt_high:g} must be below tilt_open = {self.tilt_open:g}")
        return self

    @property
    def lag_on(self) -> float:  # rad
        return self.lag_on_deg * DEG

    @property
    def min_boom_rate(self) -> float:  # rad/s
        return self.min_boom_rate_deg_s * DEG

    @property
    def catchup_start(self) -> float:  # rad
        return self.catchup_start_deg * DEG

    @property
    def catchup_span(self) -> float:  # rad
        return self.catchup_span_deg * DEG


@dataclass(frozen=True)
class PumpSupply:
    """What the config says of the supply and the valve stack: with the engine speed on the bus
    the level can be set before the tilt starves, instead of found after it did. SI units; d is
    the boom direction (+1 lift, -1 lower).

    full_opening[d]: the lift section at full opening, (area_fill, lift_flow, tilt_flow,
    fed_speed): the lift's filling chamber (m^2; lowering fills the rod side, 4.4), the lift's
    inflow (full_opening_flow, m^3/s), the levelling tilt's flow (tilt_full_opening_flow, m^3/s)
    and |x1'| supply-fed (m/s); a plain tuple, which the caps unpack every tick."""

    stack: ValveStack
    lift: LiftMetering

    def __post_init__(self) -> None:
        # the full opening per direction d: config alone, read every tick the caps run
        lift = self.lift
        object.__setattr__(self, "full_opening", {
            d: (lift.area_b if d < 0 else lift.area_a, self.full_opening_flow(d), self.tilt_full_opening_flow(d),
                abs(lift.supply_fed_speed(float(d)))) for d in (-1, 1)})

    def full_opening_flow(self, d: int) -> float:
        """m^3/s the lift section takes from the supply at full opening (3.1 with the compensated drop)."""
        return self.lift.inflow(float(d))

    def tilt_full_opening_flow(self, d: int) -> float:
        """m^3/s the tilt section passes at full opening in the levelling direction, with the
        compensator's margin across it (it sets the supply pressure when lowering): 3.1. Table
        4.1's coefficients serve both sections; levelling tilts in (supply to a) while lowering."""
        c = self.stack.supply_to_a if d < 0 else self.stack.supply_to_b
        return c * math.sqrt(self.stack.margin)

    def tilt_force_limited_flow(self, d: int, force: float, area_a: float, area_b: float) -> float:
        """m^3/s the tilt section passes at full opening in the levelling direction when the
        compensator can raise the supply no higher than relief, against the tilt force `force`
        (N, p_in A_in - p_out A_out of the filling chamber, from the measured p2a, p2b): the
        force balance with the meter-in and meter-out orifices at one opening (3.1-3.4 with the
        cylinder's static force balance, felfw.control.operating_point.section_point). A tilt
        curling a full bucket needs a chamber pressure near relief; the margin across its
        meter-in orifice then shrinks and with it the flow, whatever its opening. Lowering with
        ESL tilts in (supply -> a, b -> tank), lifting tilts out (supply -> b, a -> tank)."""
        st = self.stack
        if d < 0:
            m = Metering(area_a, area_b, st.supply_to_a, st.b_to_tank, force)
        else:
            m = Metering(area_b, area_a, st.supply_to_b, st.a_to_tank, force)
        return m.area_in * section_point(m, st.relief_pressure, st).speed

    def full_opening_speed(self, d: int, p_drain: float | None) -> float:
        """|x1'| at full lift opening (m/s): the supply-fed speed, or, when the load pulls harder
        than the meter-out orifice holds (a full bucket lowering), the faster speed the drain
        orifice lets through at the draining chamber's pressure p_drain (Pa; the filling side
        cavitates and the pump's flow no longer sets the speed: 3.1-3.4)."""
        fed = self.full_opening[d][3]  # fed_speed; d: -1 or 1, both kept at construction
        if p_drain is None:
            return fed
        drained = abs(self.lift.drained_speed(float(d), p_drain))
        return drained if drained > fed else fed  # max(fed, drained)

    def pump_flow(self, rpm: float) -> float:
        return self.stack.pump_flow(rpm)


@dataclass(frozen=True)
class BoomLoad:
    """The load on the boom as a fraction of full scale, from the lift's chamber pressures: at
    rest the lift cylinders hold the boom's gravity torque, (p1a A_a - p1b A_b) h1' = G1 (the
    static part of eq. 3.16 through h1), and G1 grows linearly with the payload (a point mass in
    the implement), so the held force between the empty and the full-scale G1 of the config's
    model places the load. Level ground assumed (a slope changes G1 by its cosine); SI units."""

    model: object  # felfw.model.LoaderModel: static_pressure_torques(theta1, theta2, payload_kg) -> (G1, G2) N m
    full_scale_kg: float

    def __post_init__(self) -> None:
        # what static_pressure_torques looks up every call, once (level ground: pitch = roll = 0);
        # gravity_in with these is the same arithmetic, bit for bit
        # boom_gravity_pair with these is gravity_in's G1 of each, bit for bit, one trigonometry for both
        dyn = self.model.dynamics
        object.__setattr__(self, "_gravity", (dyn.boom_gravity_pair, dyn.tool_mass(0.0), dyn.tool_mass(self.full_scale_kg),
                                              *gravity_components(0.0, 0.0)))

    def fraction(self, theta1: float, theta2: float, p1a: float, p1b: float, lift) -> float:
        """0 for the empty implement, 1 at full scale (not clipped); lift: the lift CylinderGeometry."""
        pair, empty, full, gz, gx = self._gravity
        g_empty, g_full = pair(theta1, theta2, empty, full, gz, gx)
        held = (p1a * lift.area_a - p1b * lift.area_b) * lift.lever(theta1)  # N m
        return (held - g_empty) / (g_full - g_empty)


class FlowRatioLimiter:
    """The driver's boom command -> the lift command u1 under flow limitation.

    dead_zone: (bl, br) normalised current of the lift section (Fig. 3.1); the level and the
    catch-up act on the opening beyond it, where the compensated flow is proportional.
    """

    def __init__(self, geometry: LoaderGeometry, dt: float, dead_zone: tuple[float, float],
                 settings: FlowLimitSettings = FlowLimitSettings(), mitigation: bool = True,
                 margin_low: float = 0.0, supply: PumpSupply | None = None, load: BoomLoad | None = None,
                 tilt_dead_zone: tuple[float, float] | None = None) -> None:
        bl, br = float(dead_zone[0]), float(dead_zone[1])
        if not -1.0 < bl <= 0.0 <= br < 1.0:
            raise ValueError(f"lift dead zone {dead_zone!r}: expected -1 < bl <= 0 <= br < 1 (normalised current)")
        self.geometry = geometry
        self.lift, self.tilt = geometry.lift, geometry.tilt
        # the two sides of 4.4, indexed by `lowering` (False: lifting, True: lowering): the required
        # ratio from the levers (FlowRatioFeedForward.flows') and the filling chambers' areas, lift
        # then tilt (lowering fills the rod sides, lifting the piston sides)
        self._sides = ((geometry.lifting_flow_ratio_at, self.lift.area_a, self.tilt.area_b),
                       (geometry.flow_ratio_at, self.lift.area_b, self.tilt.area_a))
        self.dt = float(dt)
        self.dz = {-1: -bl, 1: br}  # dead-zone edge magnitude per command direction
        self.s = settings
        self.mitigation = bool(mitigation)
        self.margin_low = float(margin_low)
        self.supply = supply
        self.load = load  # None: the follow margin in full whatever the load
        tl, th = tilt_dead_zone if tilt_dead_zone is not None else (bl, br)
        self.tilt_dz = {-1: -float(tl), 1: float(th)}  # the tilt section's dead-zone edge per command sign
        self.tilt_spool = 0.0  # the tilt spool's modelled position (normalised current), from u2
        if supply is not None:
            self._spool_gain = min(1.0, self.dt / supply.stack.spool_time_constant)  # the tilt spool's first order
        self._derive()
        self.x1_rate = HighGainObserver(settings.differentiator_k1, dt)
        self.x2_rate = HighGainObserver(settings.differentiator_k1, dt)
        self.lift_pressures: tuple[float, float] | None = None  # (p1a, p1b) low-passed, Pa; kept across motions
        self.tilt_force_in = math.nan  # N: p2a A2a - p2b A2b, quick up, slow down (tilting in pushes a)
        self.tilt_force_out = math.nan  # N: p2b A2b - p2a A2a (tilting out pushes b)
        self.reset()
        self.saturation_level: float | None = None  # the last level found, signed as u1 (kept across motions)
        self.finds = 0
        self.predictions = 0  # motions whose level the supply estimate set before a shortage showed
        self.follow_caps = 0  # motions the follow cap (7.) held below the driver's lever
        self.releases = 0

    def retune(self, settings: FlowLimitSettings, margin_low: float) -> None:
        """New thresholds and rates (the LIVE settings) from the next step, with the level, the
        motion and the velocity estimates kept; margin_low in Pa. differentiator_k1 sets the
        observers' gains at construction: a different one is refused."""
        if settings.differentiator_k1 != self.s.differentiator_k1:
            raise ValueError("differentiator_k1 is taken at construction")
        self.s = settings
        self.margin_low = float(margin_low)
        self._derive()

    def _derive(self) -> None:
        """What step() reads of the settings every tick, in radians and per tick, once (as their
        properties compute it: the same floats)."""
        s = self.s
        self._min_rate, self._lag_on = s.min_boom_rate, s.lag_on
        self._catchup_start, self._catchup_span = s.catchup_start, s.catchup_span
        self._drain_gain = min(1.0, self.dt / s.drain_tau_s)  # the lift pressures' and a falling tilt force's low-pass
        self._force_rise_gain = min(1.0, self.dt / s.tilt_force_rise_s)

    def reset(self) -> None:
        """Forget the motion: no limit."""
        self.direction = 0
        self.level = 1.0
        self.limited = False
        self.follow = 1.0  # the follow cap (7.): the tilt valve's capacity, kept apart from the level
        self.reducing = False
        self.catchup = 1.0
        self.rest_since: float | None = None
        self.short_since: float | None = None
        self.starved_since: float | None = None  # the pump has starved the supply since (s)
        self._level_at_start = 1.0
        self.releasing = False  # an rpm rise is releasing the level
        self.released = False  # an rpm rise released the level in this motion (8.)
        self._opening_found = math.nan
        self._rpm_found = math.nan
        self.r_ref = self.r_act = self.r_difference = math.nan
        self.theta1_dot = math.nan
        self._asked = 0.0
        self.judged = False  # the ratio was judged this tick (the conditions of 1. hold)

    # -- the ratios -------------------------------------------------------------------
    def _ratios(self, theta1: float, theta2: float) -> None:
        x1, lever1 = self.lift.position_and_lever(theta1)  # m, m/rad
        x2, lever2 = self.tilt.position_and_lever(theta2)
        x1_dot = self.x1_rate.update(x1)  # m/s
        x2_dot = self.x2_rate.update(x2)
        self._lever1, self._lever2 = lever1, lever2
        self.theta1_dot = x1_dot / lever1  # rad/s
        if abs(self.theta1_dot) < self._min_rate:
            self.r_ref = self.r_act = self.r_difference = math.nan
            return
        # 4.4 on the side FlowRatioFeedForward.flows takes (its lever1 theta1_dot <= 0 is x1' < 0
        # here: |theta1'| >= min_rate): lowering's or lifting's filling chambers
        self._ratio_side = lowering = x1_dot < 0.0
        ratio_at, area1, area2 = self._sides[lowering]
        self.r_ref = ratio_at(lever1, lever2)
        self.r_act = (area2 * x2_dot) / (area1 * x1_dot)  # eq. 4.5
        self.r_difference = 1.0 - self.r_act / self.r_ref

    # -- the command ------------------------------------------------------------------
    # the clamps of the tick as conditionals: `b if b > a else a` is max(a, b) exactly (NaN and
    # ties, the first argument kept), `b if b < a else a` min(a, b), without a builtin call each
    def _opening(self, magnitude: float, d: int) -> float:
        dz = self.dz[d]
        opening = (magnitude - dz) / (1.0 - dz)
        return opening if opening > 0.0 else 0.0

    def _magnitude(self, opening: float, d: int) -> float:
        dz = self.dz[d]
        opening = opening if opening > 0.0 else 0.0
        return dz + (opening if opening < 1.0 else 1.0) * (1.0 - dz)

    def step(self, t: float, joy_boom: float, theta1: float | None, theta2: float | None, engaged: bool,
             overriding: bool = False, u2: float = 0.0, error: float = math.nan, rpm: float | None = None,
             pressures: tuple[float, float, float, float, float] | None = None) -> float:
        """One tick at time t (s): the lift command u1 for the driver's joy_boom (-1..1).

        theta1, theta2: joint angles (rad) or None when not fresh (the ratios are then not judged);
        engaged: ESL holds a reference; overriding: the driver's tilt joystick drives the tilt;
        u2: the tilt command this tick; error: gamma - gamma_ref (rad), NaN when unknown;
        rpm: engine speed, None when unknown; pressures: (ps, p1a, p1b, p2a, p2b) in Pa, None
        when not all measured. Name the arguments after theta2; the plugin's tick passes them in
        this order (a keyword call takes CPython's slower generic call path).
        """
        s = self.s
        joy = lever_position(joy_boom)  # not finite: neutral (a clamp sent NaN to -1, a full lowering)
        d = 1 if joy > s.lever_deadband else (-1 if joy < -s.lever_deadband else 0)
        self._ratio_side = None  # no ratio of 4.4 taken this tick yet
        if theta1 is not None and theta2 is not None:
            self._ratios(theta1, theta2)
        else:
            self.r_ref = self.r_act = self.r_difference = math.nan
        self.judged = False
        if self.supply is not None:  # the tilt spool: first order at the config's time constant
            self.tilt_spool += self._spool_gain * (u2 - self.tilt_spool)
        if pressures is not None:
            self._filter_pressures(pressures)
        if not engaged:
            self._forget()
            return joy
        if d == 0:
            if self.rest_since is None:
                self.rest_since = t
            elif t - self.rest_since >= s.rest_s - 1e-9:
                self._forget()
            return joy
        self.rest_since = None
        if d != self.direction:
            self._forget()
            self.direction = d
        magnitude = abs(joy)
        self._asked = magnitude
        levelling = not overriding
        if self.mitigation and levelling and self.supply is not None and theta1 is not None and theta2 is not None:
            rate = d * self._min_rate
            # r_ref depends on the side of 4.4 alone (lowering or lifting), not on the rate: the one
            # judged above serves when it was taken on the same side
            side = self._ratio_side
            lowering = self._lever1 * rate <= 0.0
            if side is not None and side == lowering:
                ratio = self.r_ref
            else:  # the levers of this tick (_ratios)
                ratio = self._sides[lowering][0](self._lever1, self._lever2)
            if ratio == ratio and ratio > 0.0:
                p_drain = self._drain_pressure(d, pressures is not None)
                speed = self.supply.full_opening_speed(d, p_drain)  # both caps' v_full
                if rpm is not None and rpm > 0 and not self.releasing:
                    self._supply_cap(ratio, d, magnitude, rpm, speed)
                self._follow_cap(ratio, theta1, theta2, d, magnitude, p_drain, speed, pressures is not None)
        moving = levelling and self.r_difference == self.r_difference and d * self.theta1_dot >= self._min_rate
        pinned = -d * u2 >= s.tilt_open  # the tilt at full opening in the levelling direction
        self.judged = judged = moving and pinned
        lag = d * error  # > 0: the bucket has fallen behind the boom's motion
        # a shortage: the tilt, fully open, gets clearly less than it needs (thesis), or a small
        # deficit has already cost more than lag_on of levelling (it integrates into the lag)
        short = judged and (self.r_difference > s.short_on or lag > self._lag_on)
        if not short:
            self.short_since = None
        elif self.short_since is None:
            self.short_since = t
        if short and not self.reducing and t - self.short_since >= s.confirm_s - 1e-9:
            self.reducing = True
            self.limited = True
            self.level = min(self.level, magnitude, self.follow)  # from the command the boom gets now
            self._level_at_start = self.level
            self.releasing = False  # a shortage at the new rpm: find its level
        if self.reducing:
            if judged and self.r_difference > s.short_off:
                floor = self._magnitude(s.floor_opening, d)
                self.level = max(floor, self.level - s.gain * self.r_difference * self.dt)
            else:
                self.reducing = False
                self.finds += self.level < self._level_at_start - 0.005  # a reduction that moved the level
                # headroom: at the bare saturation the tilt would sit at full opening, partly
                # starved, and the ESL law winds up against it
                opening = self._opening(self.level, d) * (1.0 - s.headroom)
                self.level = max(self._magnitude(s.floor_opening, d), self._magnitude(opening, d))
                self._found(d, rpm)
        elif self.limited:
            self._rescale(rpm, magnitude, d)
        target = 1.0
        if (self.limited or self.follow < magnitude) and levelling and lag == lag:
            target = 1.0 - (lag - self._catchup_start) / self._catchup_span
            target = target if target > 0.0 else 0.0
            target = target if target < 1.0 else 1.0
        # quick attack, slow release: the boom slows within ~1/catchup_attack s (no jerk on the load)
        # and speeds up again gradually, so the catch-up loop (boom rate -> ESL error -> boom rate)
        # cannot ring through the valve and boom lags
        if target < self.catchup:
            step = self.catchup - s.catchup_attack * self.dt
            self.catchup = step if step > target else target
        else:
            step = self.catchup + s.catchup_release * self.dt
            self.catchup = step if step < target else target
        allowed = magnitude  # min(magnitude, level, follow)
        if self.level < allowed:
            allowed = self.level
        if self.follow < allowed:
            allowed = self.follow
        applied = self._magnitude(self._opening(allowed, d) * self.catchup, d) if allowed > self.dz[d] else allowed
        use = -d * u2  # the tilt command in the levelling direction
        tilt_excess = (use - s.tilt_high) / (1.0 - s.tilt_high)
        supply_excess = -math.inf
        pumps = True  # a lost margin is the pump's
        if pressures is not None and self.margin_low > 0:
            ps, p1a, p1b, p2a, p2b = pressures
            # the filling chambers' higher pressure: lowering fills the rod sides (4.4)
            fill = (p2a if p2a > p1b else p1b) if d < 0 else (p2b if p2b > p1a else p1a)
            supply_excess = (self.margin_low - (ps - fill)) / self.margin_low
            if self.released and supply_excess > 0.0 and self.supply is not None:
                pumps = self._pump_starved(ps, d)  # after a release, only the pump's own (8.)
        if supply_excess > 0.0 and pumps:
            if self.starved_since is None:
                self.starved_since = t
        else:
            self.starved_since = None
        settling = moving and not self.reducing and not self.releasing
        held = self.follow if self.follow < magnitude else magnitude  # min(magnitude, follow)
        free = self.level if self.limited else 1.0
        if settling and self.limited and self.level <= held:
            # the level binds (3. in the module text): the flow still limits ESL at it. The pump's
            # part (the tilt asking beyond tilt_high, the supply starved) settles the level; after a
            # release a margin lost otherwise is the tilt's and settles the follow cap below it (8.)
            own = max(tilt_excess, supply_excess if pumps else -math.inf)
            other = -math.inf if pumps else supply_excess
            if own > 0.0 and own >= other:
                self.level = self._settled(self.level, own, d)
                self._found(d, rpm)
            elif other > 0.0:
                self.follow = self._settled(self.level, other, d)
        elif settling and self.follow < (free if free < magnitude else magnitude):  # min(magnitude, free)
            # the follow cap binds: a tilt asking beyond tilt_high at it is the tilt valve's
            # capacity, settled in the cap's own state; a starved supply is the pump's, so the
            # level takes over from the cap and settles from there (the branch above). After a
            # release (8.) only a supply the pump starves for confirm_s does; any other lost
            # margin settles the cap
            if not self.released:
                if tilt_excess > 0.0:
                    self.follow = self._settled(self.follow, tilt_excess, d)
                handover = supply_excess > 0.0
            else:
                excess = max(tilt_excess, supply_excess)
                if excess > 0.0:
                    self.follow = self._settled(self.follow, excess, d)
                handover = self.starved_since is not None and t - self.starved_since >= s.confirm_s - 1e-9
            if handover:
                self.level = self.follow
                self.limited = True
                self._found(d, rpm)
        if not self.mitigation or ((self.follow if self.follow < self.level else self.level) >= magnitude and self.catchup >= 1.0) \
                or magnitude <= self.dz[d]:
            return joy  # exactly the lever (no round trip through the opening)
        return d * applied

    def _settled(self, level: float, excess: float, d: int) -> float:
        """The level's opening decayed for one tick at settle_rate x the excess (0..1)."""
        opening = self._opening(level, d) * (1.0 - self.s.settle_rate * min(1.0, excess) * self.dt)
        return max(self._magnitude(self.s.floor_opening, d), self._magnitude(opening, d))

    def _tilt_open(self, d: int) -> bool:
        """The tilt spool (modelled from u2) beyond its dead zone in the levelling direction."""
        return -d * self.tilt_spool > self.tilt_dz[-d]

    def _pump_starved(self, ps: float, d: int) -> bool:
        """A supply margin lost is the pump's: the supply below relief with the tilt spool open."""
        at_relief = ps >= self.supply.stack.relief_pressure - self.margin_low
        return not at_relief and self._tilt_open(d)

    def _filter_pressures(self, pressures: tuple[float, float, float, float, float]) -> None:
        """The low-passed lift chamber pressures and tilt forces, from (ps, p1a, p1b, p2a, p2b) in Pa."""
        _, p1a, p1b, p2a, p2b = pressures
        if self.lift_pressures is None:
            self.lift_pressures = (p1a, p1b)
        else:
            a = self._drain_gain
            fa, fb = self.lift_pressures
            self.lift_pressures = (fa + a * (p1a - fa), fb + a * (p1b - fb))
        f_in = p2a * self.tilt.area_a - p2b * self.tilt.area_b  # N, the force balance of 3.4
        if self.tilt_force_in != self.tilt_force_in:
            self.tilt_force_in, self.tilt_force_out = f_in, -f_in
            return
        rise, fall = self._force_rise_gain, self._drain_gain
        old = self.tilt_force_in
        self.tilt_force_in = old + (rise if f_in > old else fall) * (f_in - old)
        f_out, old = -f_in, self.tilt_force_out
        self.tilt_force_out = old + (rise if f_out > old else fall) * (f_out - old)

    def _drain_pressure(self, d: int, pressures_fresh: bool) -> float | None:
        """Pa: the low-passed pressure of the lift's draining chamber (lowering drains the piston
        side), None when not measured or out of what oil can have (a transducer stuck out of
        range: the supply-fed speed, a weaker cap, never a stronger one)."""
        if not pressures_fresh or self.lift_pressures is None:
            return None
        p = self.lift_pressures[0 if d < 0 else 1]
        return p if 0.0 <= p <= self.supply.stack.relief_pressure * RELIEF_SLACK else None

    def _supply_cap(self, ratio: float, d: int, magnitude: float, rpm: float, speed: float) -> None:
        """Keep the lift opening S where the pump feeds the lift and the levelling tilt together (4.4):

            S q1_full + r_ref A_fill S v_full <= q_pump

        q1_full is the lift's compensated supply flow at full opening; v_full its cylinder speed
        at full opening, which a pulling load raises above q1_full / A_fill (see
        PumpSupply.full_opening_speed): the tilt must follow the boom's speed, not the lift's
        inflow. No headroom here: a lever that the pump can follow passes untouched, and a
        shortage the estimate misses is still found (and given its headroom) by the ratio test.
        This is the pump's shortage: it sets the level, which an rpm rise releases (5.)."""
        sup = self.supply
        area_fill, lift_flow, _, _ = sup.full_opening[d]  # lowering fills the rod side (4.4)
        tilt_need = ratio * area_fill * speed  # m^3/s at S = 1; speed: full_opening_speed(d, p_drain)
        opening = sup.stack.pump_flow(rpm) / (lift_flow + tilt_need)
        floor = self.s.floor_opening
        cap = self._magnitude(floor if floor > opening else opening, d)
        if cap < (self.level if self.level < magnitude else magnitude):  # min(magnitude, level)
            if not self.limited:
                self.predictions += 1
            self.level = cap
            self.limited = True
            self._found(d, rpm)

    def _follow_cap(self, ratio: float, theta1: float, theta2: float, d: int, magnitude: float, p_drain: float | None,
                    speed: float, pressures_fresh: bool) -> None:
        """The follow cap (7.): keep S where the tilt section, fully open, passes what levelling
        needs at the boom's speed (4.4),

            r_ref A_fill S v_full <= (1 - follow_margin w) q2_full,

        w = clip((f - follow_load_from) / (1 - follow_load_from), 0, 1), f the load on the boom
        as a fraction of full scale (BoomLoad, from the low-passed p1a, p1b; lowering only, and
        only on a measured drain): an empty or light load keeps the bare cap. q2_full is the
        tilt valve's capacity at the compensator's margin (and, with tilt_force_limit, against
        its measured force with the supply at relief): a fixed limit of the machine, not of the
        pump's flow, so it has its own state, is not the saturation level and no rpm rise
        releases it. It only lowers within a motion, like the level."""
        sup = self.supply
        area_fill, _, tilt_flow, _ = sup.full_opening[d]
        if d < 0 and p_drain is not None:
            # lowering only (lifting is fed, at most the pump's), on a measured drain, and growing
            # with the load: the overshoot is a heavy load's
            weight = 1.0
            if self.load is not None:
                p1a, p1b = self.lift_pressures
                f = self.load.fraction(theta1, theta2, p1a, p1b, self.lift)
                weight = (f - self.s.follow_load_from) / (1.0 - self.s.follow_load_from)
                weight = weight if weight > 0.0 else 0.0
                weight = weight if weight < 1.0 else 1.0
            tilt_flow *= 1.0 - self.s.follow_margin * weight
        force = self.tilt_force_in if d < 0 else self.tilt_force_out
        if self.s.tilt_force_limit and pressures_fresh and force == force:  # the tilt's force limit: the supply stops at relief
            tilt_flow = min(tilt_flow, sup.tilt_force_limited_flow(d, force, self.tilt.area_a, self.tilt.area_b))
        opening, floor = tilt_flow / (ratio * area_fill * speed), self.s.floor_opening
        cap = self._magnitude(floor if floor > opening else opening, d)
        if cap < (self.follow if self.follow < magnitude else magnitude):  # min(magnitude, follow)
            if self.follow >= magnitude:
                self.follow_caps += 1
            self.follow = cap

    def _found(self, d: int, rpm: float | None) -> None:
        """The level is the saturation level for the pump flow at this rpm."""
        self.saturation_level = d * self.level
        self._opening_found = self._opening(self.level, d)
        self._rpm_found = rpm if rpm is not None and rpm > 0 else math.nan

    def _rescale(self, rpm: float | None, magnitude: float, d: int) -> None:
        """The level against the pump flow since the find: an rpm rise releases it (rising at
        release_rate; a shortage that remains is found again at the new rpm), a fall scales its
        opening down with the flow at once."""
        if rpm is None or not rpm > 0 or self._rpm_found != self._rpm_found:
            return
        ratio = rpm / self._rpm_found
        if ratio >= 1.0 + self.s.rpm_rise or self.releasing:
            self.releasing = self.released = True
            self.level = min(1.0, self.level + self.s.release_rate * self.dt)
            if self.level >= magnitude:  # released: the driver's command passes again
                self.releasing = False
                self.releases += 1
                self._rpm_found = rpm
        elif ratio < 1.0:
            self.level = min(self.level, self._magnitude(self._opening_found * ratio, d))

    def _forget(self) -> None:
        keep = self.saturation_level, self.finds, self.predictions, self.follow_caps, self.releases
        self.reset()
        self.saturation_level, self.finds, self.predictions, self.follow_caps, self.releases = keep

    def limits(self) -> tuple[bool, bool]:
        """(short_limiting, follow_limiting) with one look at which limit binds: the follow cap
        when it holds the command below the driver's and the level, else the level when it
        holds it below the driver's, else the catch-up (short with the level limited)."""
        level = self.level if self.limited else 1.0
        asked = self._asked
        if self.follow < (level if level < asked else asked):  # min(asked, level)
            return False, True
        if self.limited and self.level < self._asked:
            return True, False
        catching_up = self.catchup < 1.0
        return catching_up and self.limited, catching_up and not self.limited

    @property
    def short_limiting(self) -> bool:
        """The pump's shortage holds the command below the driver's now: the level (1.-6.) binds
        (no higher than the follow cap), or the catch-up with the level limited and no cap binding."""
        return self.limits()[0]

    @property
    def follow_limiting(self) -> bool:
        """The follow cap (7.) holds the command below the driver's and below the level now, or
        the catch-up does with no shortage limit."""
        return self.limits()[1]

    @property
    def limiting(self) -> bool:
        """Anything holds the command below the driver's now."""
        return self.short_limiting or self.follow_limiting


__all__ = ["BoomLoad", "FlowLimitSettings", "FlowRatioLimiter", "PumpSupply"]
