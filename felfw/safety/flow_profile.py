"""The time-optimal lift cylinder velocity for a given pump flow while self-levelling holds the
implement angle (thesis 4.2, Fig. 4.3). No I/O.

With ESL the tilt cylinder must take r_ref times the lift's inflow (eq. 4.4, lifting with the
piston-side areas), so a flow Q moves the boom at most at the rate where lift plus tilt inflow
equal Q. Along the stroke r_ref and the lever arms change (h1, h2), so the fastest motion that
levels all the way has a non-constant cylinder velocity: at each lift position the largest
velocity the flow allows, capped where the lift section's full opening passes less than that
(pressure-compensated: Table 4.1 coefficient at the compensator margin). Integrating dx1 / |v1|
over the stroke gives its travel time, against a constant velocity that is feasible everywhere.

The boom command for that velocity assumes the compensated meter-in flow (no cavitation of the
filling chamber); with a heavy load pulling the boom down it falls faster than that, which is why
the firmware's flow limiter finds its level by feedback instead (felfw.safety.flow_limit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from felfw.control.feedforward import FlowRatioFeedForward
from felfw.model import LoaderModel

LPM = 1e-3 / 60.0  # m^3/s per L/min


@dataclass(frozen=True)
class FlowProfile:
    """Arrays over the levelable part of the stroke, in the order of the motion (SI)."""

    direction: str
    flow: float  # m^3/s
    gamma: float  # rad, the held implement angle
    x1: np.ndarray  # m, lift cylinder position
    theta1: np.ndarray  # rad
    theta2: np.ndarray  # rad, the tool angle that holds gamma
    r_ref: np.ndarray  # required tilt/lift flow ratio (4.4)
    velocity: np.ndarray  # m/s, lift cylinder velocity (signed: < 0 lowering)
    theta1_dot: np.ndarray  # rad/s
    lift_flow: np.ndarray  # m^3/s into the lift's filling chamber
    tilt_flow: np.ndarray  # m^3/s into the tilt's filling chamber
    command: np.ndarray  # normalised u1 of the compensated lift section for that flow
    valve_limited: np.ndarray  # bool: the lift section's full opening, not the pump, limits here
    travel_time: float  # s over the levelable stroke
    constant_time: float  # s at the largest constant velocity feasible everywhere

    @property
    def stroke(self) -> float:
        return float(abs(self.x1[-1] - self.x1[0]))


def time_optimal_lift(model: LoaderModel, flow_m3_per_s: float, *, lift_flow_max: float, dead_zone: tuple[float, float],
                      gamma: float = 0.0, direction: str = "lowering", points: int = 200) -> FlowProfile:
    """The profile for a pump flow (m^3/s) holding implement angle gamma (rad, tractor frame).

    lift_flow_max: m^3/s the lift section passes at full opening in this direction;
    dead_zone: (bl, br) normalised current of the lift section (Fig. 3.1).
    """
    if not flow_m3_per_s > 0:
        raise ValueError(f"pump flow {flow_m3_per_s!r} m^3/s: expected > 0")
    if direction not in ("lowering", "lifting"):
        raise ValueError(f"direction {direction!r}: expected lowering or lifting")
    if points < 10:
        raise ValueError(f"points {points!r}: expected >= 10")
    ff = FlowRatioFeedForward(model.geometry)
    lo1, hi1 = model.boom_range
    lo2, hi2 = model.tool_range
    th1 = np.linspace(hi1, lo1, points) if direction == "lowering" else np.linspace(lo1, hi1, points)
    th2 = model.kinematics.theta2_for_gamma(gamma, th1)
    keep = (th2 >= lo2) & (th2 <= hi2)
    if keep.sum() < 2:
        raise ValueError(f"implement angle {math.degrees(gamma):.1f} deg: no boom position levels it within the "
                         f"tool range {math.degrees(lo2):.0f}..{math.degrees(hi2):.0f} deg")
    th1, th2 = th1[keep], th2[keep]
    sign = -1.0 if direction == "lowering" else 1.0
    rows = []
    for a1, a2 in zip(th1, th2, strict=True):
        unit = ff.flows(float(a1), float(a2), sign)  # the flows at 1 rad/s of boom rate
        rate = flow_m3_per_s / (unit.lift_m3_per_s + unit.tilt_m3_per_s)  # rad/s: lift + tilt = Q
        capped = rate * unit.lift_m3_per_s > lift_flow_max
        if capped:
            rate = lift_flow_max / unit.lift_m3_per_s
        rows.append((unit.ratio, rate, rate * unit.lift_m3_per_s, rate * unit.tilt_m3_per_s, capped))
    r_ref, rate, q1, q2, capped = (np.array(c) for c in zip(*rows, strict=True))
    lever = np.array([model.lift.lever(float(a)) for a in th1])
    velocity = sign * rate * lever
    x1 = np.array([float(model.lift.position(float(a))) for a in th1])
    edge = -dead_zone[0] if direction == "lowering" else dead_zone[1]
    command = sign * (edge + (q1 / lift_flow_max) * (1.0 - edge))
    dx = np.abs(np.diff(x1))
    travel = float(np.sum(dx / (0.5 * (np.abs(velocity[1:]) + np.abs(velocity[:-1])))))
    constant = float(abs(x1[-1] - x1[0]) / np.min(np.abs(velocity)))
    return FlowProfile(direction, float(flow_m3_per_s), float(gamma), x1, th1, th2, r_ref, velocity, sign * rate,
                       q1, q2, command, capped.astype(bool), travel, constant)


__all__ = ["LPM", "FlowProfile", "time_optimal_lift"]
