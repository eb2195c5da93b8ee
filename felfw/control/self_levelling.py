"""The ESL supervisor: engage, reference, driver override, lift/lower mode selection with
bumpless switching, feed-forward, valve map. Pure: the plugin feeds it signals. No I/O.

- Engage: on the rising edge of the driver's ESL switch the reference is the gamma of that
  moment (the implement angle the driver chose).
- Override: while the driver holds the tilt joystick outside its dead band the joystick
  drives the tilt section directly and the reference follows gamma, so on release ESL
  holds the new angle. The laws keep observing the applied command meanwhile.
- Modes: the boom motion (estimated boom rate with hysteresis) picks the law for lifting,
  lowering and standstill; the thesis found a linear law enough while lifting (gravity
  helps the tilt out) and the proposed law needed while lowering. All laws of the schedule
  run every tick and track the applied command (felfw.control.tilt_controllers), and a
  switch blends the outgoing into the incoming demand over blend_s: no bump in u2.
- A fault (invalid input) puts the tilt section to neutral and disengages until the
  driver switches ESL off and on again.
- Not finite: a NaN or infinite tilt joystick is neutral (0, not overriding). A law demand
  that is not finite (a NaN gamma, theta or boom rate reaching the laws, a rate gain at a
  degenerate lever) faults ESL that tick (fault(), nonfinite_demand set): u2 is 0 and the laws
  do not track it, so their NaN state is never used again (the next engage resets them). It is
  judged on each of the tick's three branches: the clamp to the valve's rate gains, the
  driver's override, and the standstill hold (it sends 0 whatever the demand, but the laws
  still step there: a NaN boom rate through the feed-forward would stay in their state).
  A conditional clamp sends NaN to a bound (full tilt out): none of the tick's does.
- Standstill hold: with the boom still, the tool is held by the closed tilt valve, not by
  the law. The laws answer the angle sensors' noise (gamma carries two of them, ~0.04 deg
  std), and the dead-zone compensation's bridge turns a noise-sized demand into a current
  swing of +-0.2 across the dead zone: the tilt command chattered ~17 /s after every stop
  without moving the tool. So once the boom has been still for hold_settle_s (the law
  finishes the stop's transient first) and the error, low-passed over hold_filter_s, is
  inside hold_band (enter, rad), u2 is neutral until the filtered error
  leaves hold_band_exit or the boom moves again (hysteresis: the filtered noise, ~0.007 deg,
  never crosses the gap). A machine whose tilt dead zone is wider than the config's (+-0.05
  per side, issue 14) can leave the law dithering inside it, the valve shut, the tool still,
  just outside the entry band: after hold_patience_s more the hold also takes an error within
  the middle of the two bands. The laws keep tracking the neutral command, so leaving the hold
  is bumpless.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Mapping

from felfw.control.feedforward import FlowRatioFeedForward
from felfw.control.tilt_controllers import TiltController
from felfw.control.valve import TiltValveMap, lever_position

INF = math.inf  # a module name: the clamps' finiteness bound (not -INF < x < INF is not isfinite(x), no call)


class BoomMotion(enum.IntEnum):
    STATIONARY = 0
    LIFTING = 1
    LOWERING = -1


# the members as module names: an Enum class attribute costs ~50 ns a look-up, ~6 a tick
STATIONARY, LIFTING, LOWERING = BoomMotion.STATIONARY, BoomMotion.LIFTING, BoomMotion.LOWERING


class MotionDetector:
    """Boom motion from the estimated boom rate (rad/s) with hysteresis, so that noise on a
    standing boom or a slow creep never toggles the law."""

    def __init__(self, on_rate: float, off_rate: float) -> None:
        if not 0.0 < off_rate < on_rate:
            raise ValueError(f"boom motion thresholds: expected 0 < off ({off_rate!r}) < on ({on_rate!r}) rad/s")
        self.on_rate, self.off_rate = on_rate, off_rate
        self.state = STATIONARY

    def update(self, theta1_dot: float) -> BoomMotion:
        if self.state == STATIONARY:
            if theta1_dot > self.on_rate:
                self.state = LIFTING
            elif theta1_dot < -self.on_rate:
                self.state = LOWERING
        elif abs(theta1_dot) < self.off_rate:
            self.state = STATIONARY
        elif self.state == LIFTING and theta1_dot < -self.on_rate:
            self.state = LOWERING
        elif self.state == LOWERING and theta1_dot > self.on_rate:
            self.state = LIFTING
        return self.state


@dataclass
class ModeSchedule:
    """Which law runs in which boom motion (names of the laws given to SelfLevelling)."""

    lowering: str = "proposed"
    lifting: str = "proposed"
    stationary: str = "proposed"
    on_rate: float = math.radians(1.0)  # rad/s
    off_rate: float = math.radians(0.4)  # rad/s
    blend_s: float = 0.2  # s

    def law_for(self, motion: BoomMotion) -> str:
        if motion == LOWERING:
            return self.lowering
        if motion == LIFTING:
            return self.lifting
        return self.stationary

    def names(self) -> list[str]:
        return list(dict.fromkeys([self.lowering, self.lifting, self.stationary]))


class SelfLevelling:
    def __init__(
        self,
        laws: Mapping[str, TiltController],
        schedule: ModeSchedule,
        valve: TiltValveMap,
        dt: float,
        feedforward: FlowRatioFeedForward | None = None,
        joystick_deadband: float = 0.05,
        hold_band: tuple[float, float] | None = None,
        hold_filter_s: float = 0.2,
        hold_settle_s: float = 0.3,
        hold_patience_s: float = 1.0,
    ) -> None:
        """hold_band: (enter, exit) of the standstill hold on the filtered error, rad; None: no
        hold (the law acts on every sample)."""
        missing = [n for n in schedule.names() if n not in laws]
        if missing:
            raise ValueError(f"ESL schedule names {missing} but the laws are {sorted(laws)}")
        if not 0.0 <= joystick_deadband < 1.0:
            raise ValueError(f"joystick dead band {joystick_deadband!r}: expected 0..1 (normalised)")
        self.laws = {n: laws[n] for n in schedule.names()}
        # the tick's loops and the law of each motion, fixed with the laws: ~4 calls a tick fewer
        self._law_items = tuple(self.laws.items())
        self._law_list = tuple(self.laws.values())
        self._law_of = (schedule.law_for(STATIONARY), schedule.law_for(LIFTING), schedule.law_for(LOWERING))  # [motion]
        self.schedule = schedule
        self.valve = valve
        self.dt = float(dt)
        self.feedforward = feedforward
        self.deadband = float(joystick_deadband)
        self.detector = MotionDetector(schedule.on_rate, schedule.off_rate)
        if hold_band is not None and not 0.0 < hold_band[0] < hold_band[1]:
            raise ValueError(f"ESL hold band {hold_band!r}: expected 0 < enter < exit (rad)")
        if not hold_filter_s > 0.0:
            raise ValueError(f"ESL hold filter {hold_filter_s!r}: expected > 0 s")
        self.hold_band = hold_band
        self._hold_follow = 1.0 - math.exp(-self.dt / hold_filter_s)  # first-order low-pass per tick
        self.hold_settle_s = float(hold_settle_s)
        self.hold_patience_s = float(hold_patience_s)
        self.holding = False
        self._err_f = 0.0  # rad: the low-passed error gamma_ref - gamma
        self._still_s = 0.0  # s the boom has been still
        self.engaged = False
        self.faulted = False  # latched until the driver switches ESL off
        self.nonfinite_demand = False  # the fault was step's: a demand or rate gain not finite (fault())
        self.overriding = False
        self.gamma_ref = math.nan
        self.active = schedule.stationary
        self._previous = self.active
        self._blend = 1.0  # 0 -> 1 while switching from _previous to active
        self.rate = 0.0  # applied tilt rate demand, rad/s
        self.r_ff = 0.0  # feed-forward part, rad/s
        self.u2 = 0.0

    @property
    def motion(self) -> BoomMotion:
        return self.detector.state

    def fault(self, nonfinite_demand: bool = False) -> float:
        """An input went bad: neutral now, and stay off until the driver re-engages.
        nonfinite_demand: step's own fault, the laws' demand or the valve's rate gains not finite
        (read by the plugin, which names it); any later fault() sets it again, to its own cause."""
        self.faulted = True
        self.nonfinite_demand = nonfinite_demand
        self.engaged = False
        self.overriding = False
        self.u2 = 0.0
        self.rate = 0.0
        return 0.0

    def step(self, gamma: float, theta1: float, theta2: float, theta1_dot: float, enabled: bool, joy_tool: float,
             lift_driven: bool = False, damping_rate: float = 0.0) -> float:
        """One control period; returns the tilt current u2 (normalised, + = tilt in). lift_driven:
        the lift valve is open (its model passes flow), so the boom is never still for the hold.
        damping_rate: a tilt rate (rad/s) added to the law's demand that no law owns (the boom
        mode's damping, felfw.control.boom_damping): the laws' anti-windup tracks their own part
        of what was applied, their observers the whole delivered rate."""
        joy = lever_position(joy_tool)  # not finite: neutral, never a full lever
        if not enabled:
            self.engaged = False
            self.faulted = False
            self.overriding = False
            self.u2 = joy  # ESL off: the driver's tilt joystick as in manual control
            return self.u2
        if self.faulted:
            self.u2 = 0.0
            return 0.0
        ff = self.feedforward
        r_ff = self.r_ff = ff.rate(theta1, theta2, theta1_dot) if ff is not None else 0.0
        if not self.engaged:
            self._engage(gamma)
        motion = self.detector.update(theta1_dot)
        overriding = self.overriding = abs(joy) > self.deadband
        if overriding:
            self.gamma_ref = gamma  # the driver moves the reference
        target = self._law_of[motion]  # schedule.law_for(motion): LOWERING (-1) is the last
        if target != self.active:
            self._previous, self.active, self._blend = self.active, target, 0.0
        active, previous, gamma_ref = self.active, self._previous, self.gamma_ref
        for name, law in self._law_items:  # every law steps (they all track); the active one's demand goes out
            d = law.step(gamma, gamma_ref, r_ff)
            if name == active:
                demand = d
            if name == previous:
                outgoing = d
        if self._blend < 1.0:
            self._blend = min(1.0, self._blend + self.dt / self.schedule.blend_s) if self.schedule.blend_s > 0 else 1.0
            demand = (1.0 - self._blend) * outgoing + self._blend * demand
        # the standstill hold (module text) on the low-passed error gamma_ref - gamma
        err_f = self._err_f
        err_f = self._err_f = err_f + (gamma_ref - gamma - err_f) * self._hold_follow
        # a slow lift below the on rate (0.7-1.0 deg/s on a fleet machine at 0.45 lever) stays
        # STATIONARY; a hold there let the error run to the exit band and back, +-0.2 deg at ~1 Hz
        # (RL-80 machine 2, lift-slow full). The lift valve open towards a free boom says it is driven
        # (not the model rate's sign: at an end stop the oil spring's noise flickers it off zero).
        still = motion == STATIONARY and not lift_driven and not overriding
        still_s = self._still_s = self._still_s + self.dt if still else 0.0
        band = self.hold_band
        if band is None or still_s < self.hold_settle_s:
            holding = False
        elif self.holding:
            holding = abs(err_f) < band[1]
        elif still_s >= self.hold_settle_s + self.hold_patience_s:
            holding = abs(err_f) < 0.5 * (band[0] + band[1])
        else:
            holding = abs(err_f) < band[0]
        self.holding = holding
        valve = self.valve
        own = 0.0  # rad/s: the part of the applied rate that is not the laws' (damping_rate)
        if overriding:
            g_in, g_out = valve.rate_gains(theta2)
            u2 = joy
            applied = delivered = valve.rate_at(u2, g_in, g_out)
            # the laws' state must not take a NaN while the driver drives (module text: not finite)
            if not (-INF < demand < INF and -INF < delivered < INF):
                return self.fault(nonfinite_demand=True)
        elif holding:  # the closed valve holds the tool: no rate gains wanted
            # the laws still stepped: a NaN boom rate or feed-forward here would stay in their
            # state for good and fault ESL only when the boom next moves, naming the wrong cause
            if not -INF < demand < INF:
                return self.fault(nonfinite_demand=True)
            u2, applied, delivered = 0.0, 0.0, 0.0
        else:
            g_in, g_out = valve.rate_gains(theta2)
            if damping_rate:
                demand, own = demand + damping_rate, damping_rate
            # full opening is all the valve can do: demand clamped to -g_out..g_in (felfw.control.valve),
            # in the comparisons of the clamp; what no branch takes is not finite (module text)
            lowest = -g_out
            if lowest < demand < g_in:
                applied = demand
            elif lowest < g_in <= demand < INF:
                applied = g_in
            elif -INF < demand <= lowest < g_in:
                applied = lowest
            else:
                return self.fault(nonfinite_demand=True)
            u2 = valve.command_at(applied, g_in, g_out)
            delivered = valve.rate_at(u2, g_in, g_out)
        tracked = applied - own
        for law in self._law_list:
            law.track(tracked, delivered)
        self.rate = applied
        self.u2 = u2
        return u2

    def _engage(self, gamma: float) -> None:
        self.engaged = True
        self.nonfinite_demand = False
        self.gamma_ref = gamma
        self._err_f = 0.0
        self._still_s = 0.0
        self.holding = False
        self.detector.state = BoomMotion.STATIONARY
        for law in self.laws.values():
            law.reset(gamma, self.r_ff)
        self.active = self._previous = self.schedule.stationary
        self._blend = 1.0
