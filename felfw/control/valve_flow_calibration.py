"""The valve sections' flow gains of one machine, from the dealer's sweep. Pure, no I/O.

ESL's boom-rate feed-forward (felfw.control.boom_rate), its tilt valve map and the flow
limiter's supply estimate all come from the orifice equations (3.1-3.4) with the config's
coefficients. A real valve's coefficients differ by up to +-20 % per path (issue 14), and the
compensator's margin, the dead zone, the pins and the pressure transducers' bias add a few per
cent: a machine that lowers 15-20 % faster than its model leaves the tilt behind until the
observer has caught the difference, in every burst, and a tilt section 15 % slower than its
model lets the limiter pass a boom speed the tilt cannot follow.

Over a steady stretch of the dealer's sweep a joint moves under a known command; the model,
run on the same command (the spool's lag and dead zone, Fig. 3.1) and the measured pressure,
says how far it should have moved. The gain of the path that set the speed is the ratio

    kappa = (angle(t1) - angle(t0)) / integral_t0^t1 w_model dt

(a ratio of angles: no differentiation of a noisy angle). Which path a stretch measures:

- boom lowering, the drain a -> tank, from the measured p1a (continuity: whatever fills the
  rod side, the piston side drains the cylinder's speed); in the same stretch the inflow
  supply -> b, from the compensated margin, but only while the rod side does not cavitate
  (a pulling load drains faster than the supply fills it, and the inflow then sets nothing);
- boom lifting, the inflow supply -> a (its coefficient and the margin), when the pump does not cap it;
- tool in and out, the tilt section's inflows supply -> a and supply -> b.

The unmeasured paths (the lift's drain b -> tank, the tilt's drains) keep the config's figure.

The tilt section's dead zone (+-0.05 per side on a real valve, issue 14) from a slow ramp of
the lever (0.05 /s): just past the dead zone the compensated inflow, and so the tool's rate,
grows in proportion to the spool's travel beyond it (Fig. 3.1), so a straight line through the
rate against the spool position, where the tool moves at 0.5-8 deg/s, crosses zero at the
edge. Without it the laws' dead-zone compensation aims at the config's edge: on a machine with
a wider dead zone a small correction stays inside it, the valve shut, the law dithering.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from felfw.control.lift_metering import LiftMetering
from felfw.errors import DataError

GAIN_LIMITS = (0.6, 1.6)  # +-20 % per path and the rest: outside this the wrong valve or a sensor fault
MIN_TRAVEL_RAD = math.radians(10.0)  # a shorter stretch gives a ratio no better than the noise


@dataclass(frozen=True)
class FlowGain:
    path: str  # the calibration key it sets, e.g. "lift_a_to_tank_gain"
    gain: float  # kappa: measured travel / model travel
    travel_rad: float  # measured travel over the stretch


def spool_positions(u: np.ndarray, dt: float, time_constant: float) -> np.ndarray:
    """The spool following the command u (normalised, NaN = neutral) with the first-order lag."""
    follow = 1.0 - math.exp(-dt / time_constant)
    out = np.zeros(len(u))
    s = 0.0
    for i, v in enumerate(u):
        s += ((min(1.0, max(-1.0, float(v))) if v == v else 0.0) - s) * follow
        out[i] = s
    return out


def lift_model_rates(metering: LiftMetering, lever: Callable[[float], float], t: np.ndarray, theta1: np.ndarray,
                     u1: np.ndarray, p1a: np.ndarray, q_pump: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
    """(drained, supply-fed) boom rates (rad/s) of the model over a run: t (s), theta1 the
    calibrated boom angle (rad), u1 the lift command, p1a the piston pressure (Pa), NaN where
    missing; q_pump the pump's flow (m^3/s). The drained rate needs p1a (NaN without it)."""
    dt = float(np.median(np.diff(t)))
    spool = spool_positions(u1, dt, metering.spool_time_constant)
    drained = np.full(len(t), np.nan)
    fed = np.full(len(t), np.nan)
    for i, (th, s, p) in enumerate(zip(theta1, spool, p1a)):
        if not th == th:
            continue
        S = metering.opening(float(s))
        arm = lever(float(th))
        fed[i] = metering.supply_fed_speed(S, q_pump) / arm
        if p == p:
            drained[i] = metering.drained_speed(S, float(p)) / arm
    return drained, fed


def tilt_model_rate(supply_to_a: float, supply_to_b: float, margin: float, area_a: float, area_b: float,
                    lever: Callable[[float], float], dead_zone: tuple[float, float], time_constant: float,
                    t: np.ndarray, theta2: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """The tool rate (rad/s, + = tilt in) the compensated inflow gives: tilt in fills a through
    supply -> a, tilt out fills b through supply -> b (3.1, 3.3 with the margin across them)."""
    from felfw.control.valve import spool_opening

    dt = float(np.median(np.diff(t)))
    spool = spool_positions(u2, dt, time_constant)
    out = np.full(len(t), np.nan)
    root = math.sqrt(margin)
    for i, (th, s) in enumerate(zip(theta2, spool)):
        if not th == th:
            continue
        S = spool_opening(float(s), *dead_zone)
        arm = abs(lever(float(th)))
        out[i] = (supply_to_a * S * root / area_a if S >= 0.0 else supply_to_b * S * root / area_b) / arm
    return out


def travel_gain(path: str, t: np.ndarray, angle: np.ndarray, model_rate: np.ndarray,
                window: tuple[float, float]) -> FlowGain:
    """kappa of one path over window (s): the measured angle's travel over the model's."""
    where = f"flow gain {path}"
    t, angle, model_rate = (np.asarray(a, dtype=float) for a in (t, angle, model_rate))
    if not len(t) == len(angle) == len(model_rate) or len(t) < 3:
        raise DataError(f"{where}: the sweep's columns differ in length or are empty")
    sel = (t >= window[0]) & (t <= window[1]) & np.isfinite(angle) & np.isfinite(model_rate)
    if sel.sum() < 3:
        raise DataError(f"{where}: no samples in the stretch {window[0]:g}-{window[1]:g} s")
    idx = np.flatnonzero(sel)
    i0, i1 = idx[0], idx[-1]
    travel = float(angle[i1] - angle[i0])
    dt = np.diff(t[i0:i1 + 1])
    w = model_rate[i0:i1 + 1]
    w = np.where(np.isfinite(w), w, 0.0)
    modelled = float(np.sum(0.5 * (w[1:] + w[:-1]) * dt))  # trapezoid
    if abs(travel) < MIN_TRAVEL_RAD:
        raise DataError(f"{where}: the joint moved {math.degrees(travel):.1f} deg in {window[0]:g}-{window[1]:g} s; "
                        f"the stretch needs at least {math.degrees(MIN_TRAVEL_RAD):.0f} deg")
    gain = travel / modelled if modelled != 0.0 else math.inf
    if not GAIN_LIMITS[0] <= gain <= GAIN_LIMITS[1]:
        raise DataError(f"{where}: the joint moved {math.degrees(travel):.1f} deg where the valve model says "
                        f"{math.degrees(modelled):.1f} deg (gain {gain:.3f}, expected {GAIN_LIMITS[0]}..{GAIN_LIMITS[1]}): "
                        "a wrong valve in the config, or a pressure or angle sensor fault")
    return FlowGain(path, gain, abs(travel))


RATE_FIT_S = 0.2  # s: the tool's rate is the slope of the angle over this span
EDGE_RATES_RAD_S = (math.radians(0.5), math.radians(8.0))  # where the rate is proportional to the opening


def dead_zone_edge(side: str, t: np.ndarray, angle: np.ndarray, u: np.ndarray, time_constant: float,
                   window: tuple[float, float]) -> float:
    """The current (normalised) at which the section starts to open on side "in" (u > 0, the
    angle rising) or "out" (u < 0, falling), from a slow ramp of u inside window (s)."""
    where = f"tilt dead zone ({side})"
    t, angle, u = (np.asarray(a, dtype=float) for a in (t, angle, u))
    dt = float(np.median(np.diff(t)))
    spool = spool_positions(u, dt, time_constant)
    half = max(1, int(round(0.5 * RATE_FIT_S / dt)))
    k = np.arange(-half, half + 1, dtype=float)
    filled = np.where(np.isfinite(angle), angle, np.nan)
    rate = np.full(len(t), np.nan)
    for i in range(half, len(t) - half):  # least-squares slope over the span
        seg = filled[i - half:i + half + 1]
        if np.isfinite(seg).all():
            rate[i] = float(k @ (seg - seg.mean())) / (float(k @ k) * dt)
    sign = 1.0 if side == "in" else -1.0
    sel = (t >= window[0]) & (t <= window[1]) & np.isfinite(rate) & (sign * rate > EDGE_RATES_RAD_S[0]) \
        & (sign * rate < EDGE_RATES_RAD_S[1]) & (sign * spool > 0.0)
    if sel.sum() < 20:
        raise DataError(f"{where}: the tool never moved at {math.degrees(EDGE_RATES_RAD_S[0]):.1f}-"
                        f"{math.degrees(EDGE_RATES_RAD_S[1]):.0f} deg/s during the ramp at {window[0]:g}-{window[1]:g} s")
    slope, intercept = np.polyfit(spool[sel], rate[sel], 1)
    if not slope > 0:  # more opening either way: faster that way
        raise DataError(f"{where}: the tool's rate does not grow with the lever ({slope:.3g} rad/s per unit): "
                        "is the tilt section wired the other way?")
    edge = float(-intercept / slope)
    if not 0.0 <= sign * edge < 0.6:
        raise DataError(f"{where}: the dead zone ends at {edge:+.3f} of the current, expected 0..{sign * 0.6:+.1f}")
    return edge


def tilt_dead_zone(cfg) -> tuple[float, float]:
    """The tilt section's dead zone: the dealer's measurement (calibration section) where there
    is one, else the hydraulics section's (the valve's datasheet)."""
    lo, hi = cfg.hydraulics.dead_zone_normalised_current
    cal = cfg.calibration
    return (cal.tilt_dead_zone_low if cal.tilt_dead_zone_low is not None else lo,
            cal.tilt_dead_zone_high if cal.tilt_dead_zone_high is not None else hi)


__all__ = ["FlowGain", "dead_zone_edge", "lift_model_rates", "spool_positions", "tilt_dead_zone", "tilt_model_rate", "travel_gain"]
