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
pressure into the cylinder speed, through h1 into a joint rate w_model. That has no lag
but carries the model's errors (coefficient spread, the oil spring, friction, end stops). A
complementary estimate keeps the fast part of the model and the slow part of the angle:

    rate = w_model + HGO_rate(theta1 - integral of w_model)

With w_model = 0 (no command known) this is exactly the plain observer; a model error is
corrected at the observer's bandwidth, the same speed as without the model. At a boom end
stop the model rate into the stop is taken as 0.
"""

from __future__ import annotations

import math
from typing import Callable

from felfw.control.differentiators import HighGainObserver
from felfw.control.lift_metering import LiftMetering


class ValveFlowBoomRate:
    def __init__(self, metering: LiftMetering, lever: Callable[[float], float], k1: float, dt: float,
                 angle_range: tuple[float, float] = (-math.inf, math.inf), end_stop_band: float = math.radians(0.1)) -> None:
        """lever(theta1): dx1/dtheta1 of the lift cylinder, m/rad; k1: the observer gain (1/s);
        dt: the tick (s); angle_range: the boom's end stops (rad)."""
        if not metering.spool_time_constant > 0:
            raise ValueError(f"spool time constant {metering.spool_time_constant!r}: expected > 0 s")
        self.metering = metering
        self.lever = lever
        self.dt = float(dt)
        self.observer = HighGainObserver(k1, dt)
        self._follow = 1.0 - math.exp(-self.dt / metering.spool_time_constant)  # exact first-order lag per tick
        self.lo, self.hi = angle_range[0] + end_stop_band, angle_range[1] - end_stop_band
        self.reset()

    def reset(self) -> None:
        """Forget the motion: the spool at neutral, the observer restarts on the next angle."""
        self.spool = 0.0
        self.model_angle = 0.0  # rad: the integral of w_model
        self.model_rate = 0.0  # rad/s: w_model
        self.observer.value = math.nan
        self.rate = 0.0

    def update(self, theta1: float, u1: float | None, p1a: float | None, q_pump: float = math.inf) -> float:
        """The newest boom angle theta1 (rad), the lift command u1 the spool followed since the
        last tick (normalised current, None when unknown), the piston pressure p1a (Pa, None
        when not measured) and the pump flow (m^3/s, inf when the engine speed is unknown):
        the boom rate, rad/s."""
        if u1 is None or not u1 == u1:
            w = 0.0
            self.spool = 0.0
        else:
            self.spool += (min(1.0, max(-1.0, u1)) - self.spool) * self._follow
            S = self.metering.opening(self.spool)
            w = self.metering.speed(S, p1a, q_pump) / self.lever(theta1)
            if (w < 0.0 and theta1 <= self.lo) or (w > 0.0 and theta1 >= self.hi):
                w = 0.0
        self.model_angle += 0.5 * (self.model_rate + w) * self.dt  # trapezoid: the angle the model moved
        self.model_rate = w
        self.rate = w + self.observer.update(theta1 - self.model_angle)
        return self.rate


__all__ = ["ValveFlowBoomRate"]
