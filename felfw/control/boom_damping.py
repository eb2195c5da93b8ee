"""Active damping of the boom's oil-spring mode through the tilt. No I/O.

With a full load high on the lift (RL-60 + pallet-fork lifting fast, lowering slowly from the
top) the boom rocks at ~2.5 Hz on the oil spring of the lift's piston side, and ESL's own loop
sustains it: the levelling error moves the load's moment on the boom, the oil spring turns that
into boom rate, and ESL's tilt answers that rate ~0.1 s late (its spool plus the tool on the
tilt's oil spring), ~90 deg of the mode (docs/esl.md, "The boom's rocking"). Leading the boom
rate by that lag (felfw.control.boom_rate accel_lead_s) damped the mode on some machines and
started it on others. Damping it instead needs a measure of the mode without the angle
differentiator's lag, and chamber a's pressure carries one: its continuity equation (3.5),

    A_a x1' = q_a - (V_a / beta) dp1a/dt,

splits the lift cylinder's speed into the orifice's flow q_a, which moves slowly with the
lever (or is 0 with the spool shut), and the oil spring's share -(V_a / beta) dp1a/dt / A_a,
which carries the rocking. Through h1 that share is a boom rate w_s (rad/s,
ValveFlowBoomRate.spring_rate, from the measured p1a low-passed 20 ms). The damping adds to
ESL's tilt rate demand

    r_d = K w_s / (1 + T s),                                                    (D1)

the gain K and the first-order lag T set on the simulator's fleet (docs/esl.md, "Damping the
rocking"; K 2, T 0.05 s: at 2.5 Hz 0.79 K, 38 deg behind w_s). With the feed-forward's -w
(eq. 4.4, w_s is in w while the spool is open) the tilt then turns *with* the boom's rocking
instead of against it a quarter period late. The sign and the phase are the loop's, measured
(RL-60 + pallet-fork, full fork, machines 0-10, steady error of lift-fast and lower-slow): a
tilt rate in phase with -w_s (K = -1: more of the feed-forward on the rocking) made the nominal
machine rock (lift-fast 0.06 -> 0.67 deg); K = 1 (the feed-forward's rocking part cancelled)
helped little (worst 1.49 -> 1.20 deg); K = 2 without the lag left machine 3 at 1.49, with
T 0.03-0.05 s all machines <= 0.48; w_s taken ahead along its slope instead (a lead) brought
the misses back (machine 3 2.11). The lag also keeps the transducer noise's derivative out of
the valve.

It acts whether the lift spool is open or shut (the rocking after a stop is the same mode:
with it the tilt's activity after the stop fell on both fleets) and not within band of the
boom's end stops, where p1a moves against a stop, not an oil spring (the demand decays at T).
"""

from __future__ import annotations

import math


class OilSpringDamping:
    def __init__(self, gain: float, lag_s: float, dt: float,
                 angle_range: tuple[float, float] = (-math.inf, math.inf), band: float = math.radians(1.0)) -> None:
        """gain: K of D1 (tilt rate per boom rate of the oil spring, 1; 0 = off); lag_s: T of D1
        (s, > 0); dt: the tick (s); angle_range: the boom's end stops (rad); band: no damping
        this close to them (rad)."""
        if not math.isfinite(gain):
            raise ValueError(f"boom damping gain {gain!r}: expected a finite number")
        if not lag_s > 0:
            raise ValueError(f"boom damping lag {lag_s!r}: expected > 0 s")
        if not dt > 0:
            raise ValueError(f"boom damping tick {dt!r}: expected > 0 s")
        self.gain = float(gain)
        self._follow = 1.0 - math.exp(-float(dt) / float(lag_s))  # the lag's exact step for a held input
        self.lo, self.hi = angle_range[0] + band, angle_range[1] - band
        self.reset()

    def reset(self) -> None:
        self.rate = 0.0  # rad/s: r_d of D1

    def update(self, theta1: float, spring_rate: float) -> float:
        """The boom angle (rad) and the oil spring's boom rate w_s (rad/s): the tilt rate r_d
        (rad/s, + = tilt in) to add to ESL's demand."""
        target = self.gain * spring_rate if self.lo < theta1 < self.hi else 0.0
        self.rate += (target - self.rate) * self._follow
        return self.rate


__all__ = ["OilSpringDamping"]
