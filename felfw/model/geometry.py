"""Cylinder geometry: the transformations h1, h2 between joint angles and cylinder lengths
(loaders.md "Cylinders"), their lever arms, positions, chamber areas and volumes, and the
required flow ratio of eq. 4.4.

Every function takes a float (fast path) or a numpy array.
"""

from __future__ import annotations

import math

from felfw.errors import ConfigError
from felfw.model._ops import ops
from felfw.model.params import CylinderParams


class CylinderGeometry:
    """A cylinder group between two links, as a function of its joint angle (rad).

    The triangle joint - near anchor - far anchor gives
    l = sqrt(rn^2 + rf^2 - 2 rn rf cos phi) with phi = delta + sense * angle
    (lift: sense +1, phi1 = theta1 + delta1; tilt: sense -1, phi2 = delta2 - theta2).
    Chamber a is the piston side when `a_is_piston` (lift) and the rod side otherwise (tilt),
    as in the thesis notation. Areas and volumes count all cylinders of the group.
    """

    def __init__(self, p: CylinderParams, angle_range: tuple[float, float], sense: int, a_is_piston: bool, name: str) -> None:
        self.name = name
        self.count = p.count
        self.sense = float(sense)
        self.delta = p.delta_rad
        self._length_memo = (math.nan, math.nan)  # (float angle, length): the last one asked for
        self._rr = p.r_near_m * p.r_far_m
        self._r2 = p.r_near_m**2 + p.r_far_m**2
        piston = p.count * math.pi * p.bore_m**2 / 4.0
        rod_side = piston - p.count * math.pi * p.rod_m**2 / 4.0
        self.area_piston = piston  # m^2, all cylinders
        self.area_rod_side = rod_side  # m^2, all cylinders
        self.a_is_piston = a_is_piston
        self.area_a = piston if a_is_piston else rod_side
        self.area_b = rod_side if a_is_piston else piston
        self.dead_volume = p.dead_volume_per_chamber_m3 * p.count  # m^3 per chamber side, all cylinders
        self.angle_min, self.angle_max = angle_range
        for end in angle_range:
            phi = self.delta + self.sense * end
            if not 0.0 < phi < math.pi:
                raise ConfigError(
                    f"{name}: delta and angle range put the cylinder triangle angle at {math.degrees(phi):.1f} deg, "
                    "outside 0..180 deg, so length is not monotonic over the range"
                )
        l_lo, l_hi = self.length(self.angle_min), self.length(self.angle_max)
        self.length_retracted = min(l_lo, l_hi)  # m
        self.stroke = abs(l_hi - l_lo)  # m
        # the joint angle at which the cylinder is fully retracted (x = 0)
        self.angle_retracted = self.angle_min if l_lo < l_hi else self.angle_max
        self._lever_memo = (math.nan, math.nan)  # (float angle, lever): the last one asked for

    # -- h: angle -> length --------------------------------------------------------------
    def length(self, angle):
        """Cylinder length l(angle), m."""
        if type(angle) is float:
            # the firmware's 5 calls a tick (watchdog, ESL's oil spring, flow limit; one shared model,
            # LoaderModel.from_sections) at 2 angles: math without ops()' look-up, the last one kept
            at, value = self._length_memo
            if angle == at:
                return value
            value = math.sqrt(self._r2 - 2.0 * self._rr * math.cos(self.delta + self.sense * angle))
            self._length_memo = (angle, value)
            return value
        m = ops(angle)
        return m.sqrt(self._r2 - 2.0 * self._rr * m.cos(self.delta + self.sense * angle))

    def lever(self, angle):
        """dl/dangle, m/rad: the lever arm that turns cylinder force into joint torque."""
        if type(angle) is float:
            # ~6 calls a tick per cylinder, ~4 of them at the angle of the call before (the measured
            # angle: payload regression, ESL's boom rate, end stops, flow limit)
            at, value = self._lever_memo
            if angle == at:
                return value
            value = self._lever(angle, math)
            self._lever_memo = (angle, value)
            return value
        return self._lever(angle, ops(angle))

    def _lever(self, angle, m):
        phi = self.delta + self.sense * angle
        return self.sense * self._rr * m.sin(phi) / m.sqrt(self._r2 - 2.0 * self._rr * m.cos(phi))

    def position_and_lever(self, angle: float) -> tuple[float, float]:
        """(position(angle), lever(angle)) for one float angle: their memos, or the trigonometry
        once for both (the flow limiter's tick asks both of each cylinder); the same floats, bit
        for bit (lever's square root is the length)."""
        at, length = self._length_memo
        at_lever, lever = self._lever_memo
        if angle != at or angle != at_lever:
            phi = self.delta + self.sense * angle
            length = math.sqrt(self._r2 - 2.0 * self._rr * math.cos(phi))
            lever = self.sense * self._rr * math.sin(phi) / length
            self._length_memo = (angle, length)
            self._lever_memo = (angle, lever)
        return length - self.length_retracted, lever

    def length_and_lever(self, angle: float) -> tuple[float, float]:
        """(l, dl/dangle) for one float angle, sharing the trigonometry (simulator hot path)."""
        phi = self.delta + self.sense * angle
        length = math.sqrt(self._r2 - 2.0 * self._rr * math.cos(phi))
        return length, self.sense * self._rr * math.sin(phi) / length

    # -- positions ------------------------------------------------------------------------
    def position(self, angle):
        """Cylinder position x, m (0 = fully retracted)."""
        if type(angle) is float:
            # length()'s memo and formula in this call (the watchdog's disagreement asks x of the
            # measured angles first in the tick: one call each, not two)
            at, length = self._length_memo
            if angle != at:
                length = math.sqrt(self._r2 - 2.0 * self._rr * math.cos(self.delta + self.sense * angle))
                self._length_memo = (angle, length)
            return length - self.length_retracted
        return self.length(angle) - self.length_retracted

    def angle_from_position(self, x):
        """Inverse of position(): the joint angle (rad) for a cylinder position x (m)."""
        m = ops(x)
        length = x + self.length_retracted
        cos_phi = m.clip((self._r2 - length * length) / (2.0 * self._rr), -1.0, 1.0)
        return (m.acos(cos_phi) - self.delta) / self.sense

    def chamber_volumes(self, x):
        """(V_a, V_b) in m^3 at position x: dead volume plus the swept part (eq. 3.5-3.6)."""
        v_piston = self.dead_volume + self.area_piston * x
        v_rod = self.dead_volume + self.area_rod_side * (self.stroke - x)
        return (v_piston, v_rod) if self.a_is_piston else (v_rod, v_piston)

    def volume_a(self, angle: float) -> float:
        """V_a (m^3) at one float joint angle: chamber_volumes(position(angle))[0] without the pair
        (ESL's boom rate asks it every tick for chamber a's oil spring)."""
        x = self.length(angle) - self.length_retracted
        if self.a_is_piston:
            return self.dead_volume + self.area_piston * x
        return self.dead_volume + self.area_rod_side * (self.stroke - x)

    def extending_force(self, p_a, p_b):
        """Hydraulic force pushing the cylinder longer, N (loaders.md: f1 = p1a A1a - p1b A1b;
        for the tilt group -fh2 with fh2 = p2a A2a - p2b A2b of eq. 3.7)."""
        if self.a_is_piston:
            return p_a * self.area_a - p_b * self.area_b
        return p_b * self.area_b - p_a * self.area_a


class LoaderGeometry:
    """Both cylinder groups of a loader: lift (h1) and tilt (h2)."""

    def __init__(self, lift: CylinderGeometry, tilt: CylinderGeometry) -> None:
        self.lift = lift
        self.tilt = tilt

    def joint_torques(self, theta1, theta2, p1a, p1b, p2a, p2b):
        """Joint torques (tau1, tau2), N m, of the chamber pressures (Pa) through h1 and h2."""
        tau1 = self.lift.extending_force(p1a, p1b) * self.lift.lever(theta1)
        tau2 = self.tilt.extending_force(p2a, p2b) * self.tilt.lever(theta2)
        return tau1, tau2

    def required_flow_ratio(self, theta1, theta2):
        """r_ref = Q2a / Q1b of eq. 4.4: tilt rod-side inflow per lift rod-side inflow that keeps
        dtheta2 = -dtheta1 (self-levelling), dimensionless and positive."""
        return self.flow_ratio_at(self.lift.lever(theta1), self.tilt.lever(theta2))

    def flow_ratio_at(self, lift_lever, tilt_lever):
        """required_flow_ratio() from the levers at hand, lift.lever(theta1) and tilt.lever(theta2) (m/rad)."""
        return -(self.tilt.area_a / self.lift.area_b) * tilt_lever / lift_lever

    def lifting_flow_ratio_at(self, lift_lever, tilt_lever):
        """The required flow ratio while lifting, from the levers at hand (m/rad): eq. 4.4 with the
        filling chambers of a lift, tilt piston side b per lift piston side a (ESL tilts out),
        dimensionless and positive; FlowRatioFeedForward.flows' lifting ratio."""
        return (self.tilt.area_b / self.lift.area_a) * abs(tilt_lever) / lift_lever
