"""Feed-forward of the boom motion through the required flow ratio (eq. 4.1-4.4). No I/O.

Self-levelling needs d(theta2)/dt = -d(theta1)/dt (4.1). In the cylinder domain (4.2-4.3)
the tilt section must pass r_ref times the flow entering the lift cylinder (4.4). Given the
estimated boom rate this gives the lift flow, the tilt flow ESL needs, and, back through h2,
the tilt rate to add to the controller's demand. The thesis names this as future work for
the transient (section 8.2); the supervisor switches it on and off.

The same quantities serve flow limitation (thesis 4.2, issue 8): ``flows`` gives the required
lift and tilt flows and their ratio, r_ref of eq. 4.4 when lowering
(``LoaderGeometry.required_flow_ratio``).
"""

from __future__ import annotations

from typing import NamedTuple

from felfw.model.geometry import LoaderGeometry


class EslFlows(NamedTuple):
    lift_m3_per_s: float  # flow into the lift cylinder's filling chamber (b lowering, a lifting), >= 0
    tilt_m3_per_s: float  # flow ESL needs into the tilt's filling chamber (a tilt in, b tilt out), >= 0
    ratio: float  # tilt / lift flow, the required flow ratio for this direction (4.4 when lowering)
    tilt_rate: float  # d(theta2)/dt that keeps gamma (rad/s, + = tilt in)


class FlowRatioFeedForward:
    def __init__(self, geometry: LoaderGeometry, gain: float = 1.0) -> None:
        """gain scales the compensation (1 = the full geometric requirement)."""
        if not 0.0 <= gain <= 1.5:
            raise ValueError(f"feed-forward gain {gain!r}: expected 0..1.5")
        self.geometry = geometry
        self.gain = float(gain)

    def flows(self, theta1: float, theta2: float, theta1_dot: float) -> EslFlows:
        """Flows that keep gamma while the boom moves at theta1_dot (rad/s)."""
        return EslFlows._make(self._flows(theta1, theta2, theta1_dot))

    def rate(self, theta1: float, theta2: float, theta1_dot: float) -> float:
        """Feed-forward tilt rate, rad/s (+ = tilt in)."""
        return self.gain * self._flows(theta1, theta2, theta1_dot)[3]

    def _flows(self, theta1: float, theta2: float, theta1_dot: float) -> tuple[float, float, float, float]:
        """EslFlows' fields as a plain tuple (ESL's tick needs only the rate: no record built)."""
        geometry = self.geometry
        lift, tilt = geometry.lift, geometry.tilt
        lever1, lever2 = lift.lever(theta1), tilt.lever(theta2)
        arm2 = abs(lever2)
        x1_dot = lever1 * theta1_dot  # m/s, + = lift cylinder extending (lifting)
        if x1_dot <= 0.0:  # lowering: rod side b fills; ESL tilts in, filling tilt chamber a (4.4)
            ratio = geometry.flow_ratio_at(lever1, lever2)
            q1 = -x1_dot * lift.area_b
            q2 = ratio * q1
            rate = q2 / tilt.area_a / arm2
        else:  # lifting: piston side a fills; ESL tilts out, filling tilt chamber b (4.4 with those areas)
            ratio = geometry.lifting_flow_ratio_at(lever1, lever2)
            q1 = x1_dot * lift.area_a
            q2 = ratio * q1
            rate = -q2 / tilt.area_b / arm2
        return q1, q2, ratio, rate
