"""Constant-velocity regions of a recorded boom motion (offline).

Payload estimation uses the quasi-static model (eq. 5.1), which holds when the boom moves at a
steady speed: inertia is negligible and the friction has a definite sign. Holds are excluded
(static friction can be anywhere inside its band), and so are starts and stops (inertia,
pressure transients). Derivatives come from a Savitzky-Golay fit (scipy), which is the
offline counterpart of the firmware's high-gain-observer differentiators.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from felfw.errors import DataError


@dataclass(frozen=True)
class RegionCriteria:
    """What counts as constant-velocity lifting or lowering.

    min_speed_rad_s: slower than this the friction is near its zero crossing and its sign unsure
        (0.5 deg/s is ~12x the speed's noise). A slow lift runs at ~1 deg/s on the nominal
        machine and below 1 deg/s on a fleet's slower ones: a 1 deg/s floor gave 22 of 50
        machines no estimate of their slow lifts.
    max_accel_rad_s2: a limit on unmodelled inertia: A11 of a loaded RL-80 is ~1.2e4 kg m^2, so
        0.05 rad/s^2 is ~600 N m, ~25 kg of payload torque for the quasi-static Paper C model;
        the friction and moment methods subtract eq. 3.15's inertia and Coriolis terms. Lifts
        stay far below (~0.005 rad/s^2); lowering decelerates through its stroke at ~0.01-0.07.
        A constant cylinder speed gives a boom speed that drifts slowly through the lever arm;
        that is steady, so there is no limit on the speed's spread, only on the acceleration.
    window_s: Savitzky-Golay window for the speed (0.4 s: 0.04 deg/s noise from 0.03 deg).
    accel_window_s: longer window for the acceleration test (1 s: ~0.0015 rad/s^2 noise).
    min_duration_s: shorter regions carry too little information.
    trim_s: cut from both ends of a region: the pressures settle after the speed does.
    relief_margin_bar: samples whose driving lift chamber (p1a lifting, p1b lowering) reads
        within this of the relief setting are not steady: there the relief valve sets the
        cylinder force, not the load, and part of the pump flow goes to tank, so the speed is
        not the load's. 10 bar: the transducers' stated 4 bar accuracy plus the few bar a relief
        valve's pressure rises from cracking to full flow. The relief setting is the machine
        config's (hydraulics.relief_pressure_bar, via PayloadRegressors.relief_pressure_Pa).
    """

    min_speed_rad_s: float = math.radians(0.5)
    max_accel_rad_s2: float = 0.05
    window_s: float = 0.4
    accel_window_s: float = 1.0
    min_duration_s: float = 1.0
    trim_s: float = 0.3
    relief_margin_bar: float = 10.0


def at_relief(speed, p1a, p1b, limit_Pa: float):
    """True where the lift's driving chamber (p1a lifting, p1b lowering; Pa) reads at or above
    limit_Pa (the relief setting less the margin). Floats (online, per tick) or arrays (offline)."""
    if not isinstance(speed, float) and np.ndim(speed):  # np.ndim of a float costs ~1 us (an exception, an array)
        return np.where(np.asarray(speed) > 0, p1a, p1b) >= limit_Pa
    return (p1a if speed > 0 else p1b) >= limit_Pa


def relief_limit_Pa(relief_Pa: float | None, margin_bar: float) -> float:
    """The driving pressure from which a sample is taken as at relief; inf without a relief setting."""
    return math.inf if relief_Pa is None else relief_Pa - margin_bar * 1e5


def sample_period(t: np.ndarray, where: str = "run") -> float:
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        raise DataError(f"{where}: cannot find a sample period from t")
    return dt


def derivatives(t: np.ndarray, x: np.ndarray, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """First and second time derivative of x by a quadratic Savitzky-Golay fit (units of x per s, per s^2)."""
    dt = sample_period(t)
    n = max(5, int(round(window_s / dt)) | 1)
    if len(x) < n:
        n = len(x) if len(x) % 2 else len(x) - 1
    if n < 5:
        z = np.zeros_like(x)
        return z, z
    from scipy.signal import savgol_filter  # here: the firmware's start imports this module, not scipy.signal

    return (
        savgol_filter(x, n, 2, deriv=1, delta=dt, mode="interp"),
        savgol_filter(x, n, 3, deriv=2, delta=dt, mode="interp"),
    )


@dataclass(frozen=True)
class Region:
    start: int  # first sample index
    stop: int  # one past the last
    direction: int  # +1 lifting, -1 lowering
    mean_speed_rad_s: float

    @property
    def slice(self) -> slice:
        return slice(self.start, self.stop)


def constant_velocity_regions(
    t: np.ndarray, theta1: np.ndarray, criteria: RegionCriteria = RegionCriteria(),
    p1a: np.ndarray | None = None, p1b: np.ndarray | None = None, relief_Pa: float | None = None,
) -> tuple[list[Region], np.ndarray]:
    """Regions of steady boom motion, and the boom speed (rad/s) of every sample. With the lift
    pressures and the relief setting (Pa), samples at relief (at_relief) split a region, and
    trim_s is cut on both sides of them as at any other break."""
    v, _ = derivatives(t, theta1, criteria.window_s)
    _, a = derivatives(t, theta1, criteria.accel_window_s)
    dt = sample_period(t)
    moving = (np.abs(v) >= criteria.min_speed_rad_s) & (np.abs(a) <= criteria.max_accel_rad_s2)
    limit = relief_limit_Pa(relief_Pa, criteria.relief_margin_bar)
    if p1a is not None and p1b is not None and math.isfinite(limit):
        moving &= ~at_relief(v, p1a, p1b, limit)
    direction = np.sign(v).astype(int)
    regions: list[Region] = []
    trim = int(round(criteria.trim_s / dt))
    min_len = int(round(criteria.min_duration_s / dt))
    i, n = 0, len(t)
    while i < n:
        if not moving[i]:
            i += 1
            continue
        j = i
        while j < n and moving[j] and direction[j] == direction[i]:
            j += 1
        lo, hi = i + trim, j - trim
        if hi - lo >= min_len:
            regions.append(Region(lo, hi, int(direction[i]), float(np.mean(v[lo:hi]))))
        i = j
    return regions, v
