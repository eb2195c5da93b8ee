"""The tilt section as the controllers see it: rate demand <-> normalised solenoid current.

Every ESL law computes a demanded tilt joint rate r = d(theta2)/dt (rad/s, + = tilt in).
This map turns it into the current u2 (normalised, + = tilt in) and back:

- geometry, known exactly: the tilt cylinder retracts at |dl2/dtheta2| m per rad of
  theta2 (h2, felfw.model);
- hydraulics, known only within bounds (eq. 3.10-3.12): a nominal cylinder speed per unit
  spool opening for tilt in (supply to the rod side, chamber a) and for tilt out (supply to
  the piston side, chamber b); the two differ (thesis 4.1: phi is larger in tilt out). They
  come from felfw.control.tuning;
- the input nonlinearity Psi of Fig. 3.1: no opening inside the dead zone [bl, br], then
  linear to full opening at +-1. Dead-zone compensation inverts it: opening v > 0 is sent
  as br + (1 - br) v, v < 0 as bl + (1 + bl) v. A narrow band around v = 0 is bridged
  linearly so the current is continuous: a jump from br to bl on every sign change of a
  small demand would make the spool cross the whole dead zone on sensor noise.
"""

from __future__ import annotations

import math
from typing import Callable

_INF = math.inf

# The tick's clamps are spelled as conditionals, not min()/max(): the same value for every finite
# input (max(a, b) is `b if b > a else a`, ties included) without a builtin call and its argument
# tuple (~0.15 us each, ~20 a tick in ESL's path). A command clamp must not turn a NaN into a bound
# as min/max do (a full command): current() and SelfLevelling.step give neutral for what is not
# finite, in the clamp's own comparisons (`-1.0 < v < 1.0` first, the bounds after).


def lever_position(joy: float) -> float:
    """A joystick reading as a lever position (-1..1): beyond the range, its end; not finite
    (NaN, +-inf), neutral. No lever reads NaN or inf (an upstream division or overflow does), so
    it carries no direction the driver chose, and a conditional clamp would send NaN to a full
    command: -1 for `x if x > -1 else -1`. The usual reading costs the clamp's two comparisons."""
    if -1.0 < joy < 1.0:
        return joy
    if 1.0 <= joy < _INF:
        return 1.0
    if -_INF < joy <= -1.0:
        return -1.0
    return 0.0


def spool_opening(u: float, bl: float, br: float) -> float:
    """Psi of Fig. 3.1: the spool opening (-1..1) at normalised current (or spool position) u,
    no opening inside the dead zone [bl, br], then linear to full opening at +-1."""
    if u > br:
        v = (u - br) / (1.0 - br)
        return v if v < 1.0 else 1.0
    if u < bl:
        v = (u - bl) / (1.0 + bl)
        return v if v > -1.0 else -1.0
    return 0.0


class TiltValveMap:
    def __init__(
        self,
        lever: Callable[[float], float],
        speed_in_m_per_s: float,
        speed_out_m_per_s: float,
        dead_zone: tuple[float, float],
        compensate_dead_zone: bool = True,
        bridge_opening: float = 0.02,
    ) -> None:
        """lever(theta2): dl2/dtheta2 in m/rad (sign ignored); speeds: nominal cylinder speed
        at full opening (m/s), tilt in and tilt out; dead_zone: (bl, br) normalised current."""
        bl, br = float(dead_zone[0]), float(dead_zone[1])
        if not -1.0 < bl <= 0.0 <= br < 1.0:
            raise ValueError(f"dead zone {dead_zone!r}: expected -1 < bl <= 0 <= br < 1 (normalised current)")
        if not (speed_in_m_per_s > 0 and speed_out_m_per_s > 0):
            raise ValueError("tilt valve speeds per unit opening must be > 0 m/s")
        if not 0.0 <= bridge_opening < 0.5:
            raise ValueError(f"dead-zone bridge {bridge_opening!r}: expected 0 <= v < 0.5 (normalised opening)")
        self._lever = lever
        self.speed_in = float(speed_in_m_per_s)
        self.speed_out = float(speed_out_m_per_s)
        self.bl, self.br = bl, br
        self.compensate = bool(compensate_dead_zone)
        self.bridge = float(bridge_opening)
        # the measured supply's scale of each speed (felfw.control.tilt_supply); 1 = the tuning's
        self.scale_in = self.scale_out = 1.0

    # -- gains ------------------------------------------------------------------------
    def rate_gains(self, theta2: float) -> tuple[float, float]:
        """(tilt in, tilt out) joint rate at full opening, rad/s, at tool angle theta2 (rad)."""
        arm = abs(self._lever(theta2))
        return self.speed_in * self.scale_in / arm, self.speed_out * self.scale_out / arm

    # -- Psi's inverse (Fig. 3.1; Psi is spool_opening) ---------------------------------
    def current(self, v: float) -> float:
        """Normalised current for a demanded opening v (-1..1); not finite (NaN, +-inf): 0, neutral."""
        # clamped to -1..1 as a lever is (a call only outside the range); a conditional clamp sent
        # NaN to -1, full tilt out: what no bound takes is neutral, no current (not the bridge's middle)
        if not -1.0 < v < 1.0:
            v = lever_position(v)
            if v == 0.0:  # only a value that is not finite comes back 0 from outside the range
                return 0.0
        if not self.compensate:
            return v
        b = self.bridge
        if v >= b:
            return self.br + (1.0 - self.br) * v
        if v <= -b:
            return self.bl + (1.0 + self.bl) * v
        hi = self.br + (1.0 - self.br) * b
        lo = self.bl - (1.0 + self.bl) * b
        return lo + (hi - lo) * (v + b) / (2.0 * b)

    # -- rate domain: ESL's tick asks rate_gains() once at its angle and maps both ways with them
    def command_at(self, rate: float, g_in: float, g_out: float) -> float:
        """Normalised current u2 for a demanded tilt rate (rad/s, + = tilt in), at the rate gains
        (g_in, g_out) of rate_gains()."""
        return self.current(rate / g_in if rate >= 0.0 else rate / g_out)

    def rate_at(self, u: float, g_in: float, g_out: float) -> float:
        """Nominal tilt rate (rad/s) that the current u gives, at the rate gains (g_in, g_out) of
        rate_gains(): what the observers are told."""
        v = spool_opening(u, self.bl, self.br)
        return v * (g_in if v >= 0.0 else g_out)
