"""The boom rate d(theta1)/dt for self-levelling: the lift valve's flow, corrected by the angle.
No I/O.

ESL's feed-forward (eq. 4.4) and its lift/lower mode need the boom rate. Differentiating the
angle alone (the high-gain observer of eq. 6.2-6.3) lags it by about 2/(k1/2) s on a ramp,
and k1 must stay below the boom's oil-spring mode (about 14.5 rad/s with a full bucket on
RL-80; felfw.control.tuning picks ~10 1/s), so the estimate trails a full-bucket lowering
that reaches 20 deg/s in 0.2 s by ~0.4 s. Over that lag the tilt falls behind by degrees
before the feedback sees it.

The firmware knows what moves the boom: the lift command it sent. The spool follows it with
the config's first-order lag, the opening follows the dead zone (Fig. 3.1), and the orifice
equations (3.1-3.4, felfw.control.lift_metering) turn the opening and the measured piston
pressure into the flow out of (lowering) or into (lifting) chamber a. The chamber's
continuity equation (3.5) splits that flow between the cylinder's motion and its oil spring,

    A_a x1' = q_a - (V_a / beta) dp1a/dt,

and through h1 x1' is a joint rate w_model. Without the oil-spring term the model read a
full-bucket burst 35-40 % low (RL-80 machine 30, lower-pulsed: -12.0 against -18.7 deg/s):
when the spool opens, p1a falls from the holding pressure and the compressed oil leaves
before the boom moves (the flow alone reads high), then the accelerated boom runs into the
restriction, p1a climbs by ~150 bar in 0.2 s and the boom falls faster than the drain
passes (the flow alone reads low). dp1a/dt comes from the measured pressure, low-passed
(pressure_filter_s). With the spool closed the term is left out: the boom rocking on its oil
spring (~15 rad/s) is then the angle's business; fed to the tilt it excites the mode (RL-80
nominal, lower-pulsed: the tilt command swung +-0.35 at 2.5 Hz after the stop, 6.7 /s).

What remains carries the model's errors (coefficient spread, friction, the relief valve, end
stops). A complementary estimate keeps the fast part of the model and the slow part of the
angle:

    rate = w_model + HGO_rate(theta1 - integral of w_model)

With w_model = 0 (no command known) this is exactly the plain observer; a model error is
corrected at the observer's bandwidth, the same speed as without the model. At a boom end
stop the model rate into the stop is taken as 0.

lead_s: the tilt section answers a command after its own spool lag, so the feed-forward
wants the boom rate that much ahead. The lift spool's path over the lead is known exactly
(the same first-order lag towards the command): the model rate is evaluated at the spool
position lead_s ahead; the angle's correction and the oil spring are today's.

accel_lead_s: the boom's own rocking is not in the spool's path. With a full load high on the
lift (RL-60 + pallet-fork, both lifting and lowering from the top) the boom rocks on its oil
spring at ~2.5 Hz; the tilt answers its command ~0.1 s late (its spool plus the fork on the
tilt's oil spring: measured on RL-60 machines 3 and 5, 2026-12-24, docs/esl.md), i.e. ~90 deg
behind the rocking, and a feed-forward that follows the rate that late feeds the mode: the
levelling error modulates the boom's load (the fork's moment), the oil spring turns that into
boom rate, and the loop oscillates (with the tilt held at a constant opening the same run is
smooth). The rate is taken accel_lead_s ahead along its own slope, d(rate)/dt low-passed over
accel_filter_s (the first-order extrapolation rate(t + T) ~ rate + T d(rate)/dt), only while
the lift valve drives a free boom farther than accel_band from its end stops (an end stop's
impact is no motion to anticipate), with the spool settled at the command (a lever step is the
spool's path, led by lead_s; the slope on top of it made the full-fork bursts worse), and never
past zero (the prediction does not reverse the boom). It damps the rocking on most fleet
machines but starts it on others, the nominal RL-60 among them: off by default (accel_lead_s 0,
the firmware's plugins/esl.py `boom_rate_accel_lead_s`), figures in docs/esl.md.
"""

from __future__ import annotations

import math
from typing import Callable

from felfw.control.differentiators import HighGainObserver
from felfw.control.lift_metering import LiftMetering
from felfw.control.valve import lever_position, spool_opening


# the spool within this of the lift command (normalised): its path is over, what the boom still does
# is the load's (the slope lead's business), not the valve's (lead_s's)
SPOOL_SETTLED = 0.01


class ValveFlowBoomRate:
    def __init__(self, metering: LiftMetering, lever: Callable[[float], float], k1: float, dt: float,
                 angle_range: tuple[float, float] = (-math.inf, math.inf), end_stop_band: float = math.radians(0.1),
                 volume_a: Callable[[float], float] | None = None, pressure_filter_s: float = 0.02,
                 lead_s: float = 0.0, accel_lead_s: float = 0.0, accel_filter_s: float = 0.03,
                 accel_band: float = math.radians(1.0)) -> None:
        """lever(theta1): dx1/dtheta1 of the lift cylinder, m/rad; k1: the observer gain (1/s);
        dt: the tick (s); angle_range: the boom's end stops (rad); volume_a(theta1): the lift's
        chamber a volume (m^3) for its oil spring, None: no oil spring; pressure_filter_s: the
        low-pass of dp1a/dt (s); lead_s: how far ahead the spool's path is taken (s); accel_lead_s:
        how far ahead the rate is taken along its low-passed slope (s, 0 = not); accel_filter_s:
        that slope's low-pass (s); accel_band: no slope lead this close to an end stop (rad)."""
        if not metering.spool_time_constant > 0:
            raise ValueError(f"spool time constant {metering.spool_time_constant!r}: expected > 0 s")
        if not pressure_filter_s > 0:
            raise ValueError(f"boom-rate pressure filter {pressure_filter_s!r}: expected > 0 s")
        if not 0.0 <= lead_s <= 1.0:
            raise ValueError(f"boom-rate lead {lead_s!r}: expected 0..1 s")
        if not 0.0 <= accel_lead_s <= 0.5:
            raise ValueError(f"boom-rate slope lead {accel_lead_s!r}: expected 0..0.5 s")
        if not accel_filter_s > 0:
            raise ValueError(f"boom-rate slope filter {accel_filter_s!r}: expected > 0 s")
        self.metering = metering
        self._bl, self._br = metering.dead_zone  # metering.opening()'s (frozen): Psi called directly twice a tick
        self.lever = lever
        self.dt = float(dt)
        self.observer = HighGainObserver(k1, dt)
        self._follow = 1.0 - math.exp(-self.dt / metering.spool_time_constant)  # exact first-order lag per tick
        self._ahead = 1.0 - math.exp(-lead_s / metering.spool_time_constant)  # the same lag over the lead
        self.volume_a = volume_a if metering.bulk_modulus < math.inf else None
        self._p_follow = 1.0 - math.exp(-self.dt / pressure_filter_s)
        self.lo, self.hi = angle_range[0] + end_stop_band, angle_range[1] - end_stop_band
        self.accel_lead_s = float(accel_lead_s)
        self._a_follow = 1.0 - math.exp(-self.dt / accel_filter_s)
        self.lead_lo, self.lead_hi = angle_range[0] + accel_band, angle_range[1] - accel_band
        self.reset()

    def reset(self) -> None:
        """Forget the motion: the spool at neutral, the observer restarts on the next angle."""
        self.spool = 0.0
        self.model_angle = 0.0  # rad: the integral of w_model
        self.model_rate = 0.0  # rad/s: w_model
        self.observer.value = math.nan
        self.rate = 0.0
        self.driving = False  # the lift valve is open towards a free boom (not into its end stop)
        self._p1a = math.nan  # Pa: the last measured piston pressure
        self.p1a_dot = 0.0  # Pa/s, low-passed
        self._u1 = 0.0  # the last lift command
        self._rate_now = math.nan  # rad/s: the last rate before the slope lead
        self.accel = 0.0  # rad/s^2: its slope, low-passed
        self.spring_rate = 0.0  # rad/s: the boom rate chamber a's oil spring takes (3.5), spool open or shut

    def update(self, theta1: float, u1: float | None, p1a: float | None, q_pump: float = math.inf) -> float:
        """The newest boom angle theta1 (rad), the lift command u1 the spool followed since the
        last tick (normalised current, None when unknown), the piston pressure p1a (Pa, None
        when not measured) and the pump flow (m^3/s, inf when the engine speed is unknown):
        the boom rate (lead_s ahead), rad/s. Beside it, spring_rate: the part of the boom's rate
        that chamber a's oil spring takes at the measured p1a's rate (eq. 3.5), whether the spool
        is open or not (felfw.control.boom_damping)."""
        # x1' (m/s) that chamber a's oil spring takes (LiftMetering.compression_speed) at the measured
        # p1a's low-passed rate; 0 without a volume or a pressure (here, not a method: a call a tick)
        if self.volume_a is None or p1a is None or not p1a == p1a:
            self._p1a = math.nan
            self.p1a_dot = 0.0
            spring = 0.0
        else:
            if self._p1a == self._p1a:
                self.p1a_dot += ((p1a - self._p1a) / self.dt - self.p1a_dot) * self._p_follow
            self._p1a = p1a
            spring = self.metering.compression_speed(self.p1a_dot, self.volume_a(theta1))
        lever = self.lever(theta1)
        self.spring_rate = spring / lever
        # clamped to -1..1 as a lever is (felfw.control.valve, a call only outside the range); not
        # finite is not known, as the valve driver sends neutral for it: +-inf is no full lever the
        # spool follows (only such a value comes back 0 from outside the range)
        if u1 is not None and not -1.0 < u1 < 1.0:
            u1 = lever_position(u1) or None
        if u1 is None:
            w = ahead = 0.0
            self.spool = 0.0
            self.driving = False
        else:
            self._u1 = u1
            spool = self.spool = self.spool + (u1 - self.spool) * self._follow
            bl, br = self._bl, self._br
            S = spool_opening(spool, bl, br)
            self.driving = (S < 0.0 and theta1 > self.lo) or (S > 0.0 and theta1 < self.hi)
            # no opening, no flow: w_model is 0 (the spool in the dead zone, ~35 % of a work cycle's ticks)
            w = self._model_rate(theta1, lever, S, p1a, q_pump, spring) if S != 0.0 else 0.0
            # w_model depends on the spool through S alone: the same opening ahead (the spool at the
            # command, both in the dead zone or both at full opening) is the same rate
            S_ahead = spool_opening(spool + (u1 - spool) * self._ahead, bl, br) if self._ahead else S
            if S_ahead == S:
                ahead = w
            else:
                ahead = self._model_rate(theta1, lever, S_ahead, p1a, q_pump, spring) if S_ahead != 0.0 else 0.0
        self.model_angle += 0.5 * (self.model_rate + w) * self.dt  # trapezoid: the angle the model moved
        self.model_rate = w
        now = ahead + self.observer.update(theta1 - self.model_angle)
        # without a slope lead (the default) its slope is not followed: nothing else reads it
        self.rate = self._slope_lead(theta1, now) if self.accel_lead_s else now
        return self.rate

    def _slope_lead(self, theta1: float, now: float) -> float:
        """now (rad/s) taken accel_lead_s ahead along its low-passed slope (module text)."""
        if self._rate_now == self._rate_now and now == now:  # a NaN rate (a NaN angle) would stay in the slope
            self.accel += ((now - self._rate_now) / self.dt - self.accel) * self._a_follow
        self._rate_now = now
        if not self.driving or not self.lead_lo < theta1 < self.lead_hi or abs(self._u1 - self.spool) > SPOOL_SETTLED:
            return now
        ahead = now + self.accel_lead_s * self.accel  # first-order extrapolation of the rate
        return ahead if ahead * now > 0.0 else 0.0

    def _model_rate(self, theta1: float, lever: float, S: float, p1a: float | None, q_pump: float,
                    spring: float) -> float:
        """w_model (rad/s) at the spool opening S, the lift's lever(theta1) given (m/rad): the
        orifices' flow less the oil spring's share (the latter only with the spool open, see the
        module text). S != 0 (the caller's: no opening is no rate)."""
        w = (self.metering.speed(S, p1a, q_pump) + spring) / lever
        # into an end stop: 0. NaN (a NaN angle: its lever) is 0 too: it would stay in the model's
        # angle, and the rate with it, for good (the observer restarts on the next finite angle)
        if w < 0.0:
            return w if theta1 > self.lo else 0.0
        if w > 0.0:
            return w if theta1 < self.hi else 0.0
        return w if w == 0.0 else 0.0


__all__ = ["ValveFlowBoomRate"]
