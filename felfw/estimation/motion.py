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
from scipy.signal import savgol_filter

from felfw.errors import DataError


@dataclass(frozen=True)
class RegionCriteria:
    """What counts as constant-velocity lifting or lowering.

    min_speed_rad_s: slower than this the friction sign and the stiction band are unsure.
    max_accel_rad_s2: above this inertia (A theta_ddot) matters. At 0.1 rad/s^2 the boom +
        1.2 t payload inertia torque is ~1 % of the payload torque.
    max_speed_spread: relative speed variation allowed inside a region.
    min_duration_s: shorter regions carry too little information.
    trim_s: cut from both ends of a region: the pressures settle after the speed does.
    window_s: Savitzky-Golay window for the derivatives.
    """

    min_speed_rad_s: float = math.radians(1.5)
    max_accel_rad_s2: float = 0.1
    max_speed_spread: float = 0.25
    min_duration_s: float = 0.6
    trim_s: float = 0.25
    window_s: float = 0.4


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
    t: np.ndarray, theta1: np.ndarray, criteria: RegionCriteria = RegionCriteria(), theta1_dot: np.ndarray | None = None
) -> tuple[list[Region], np.ndarray]:
    """Regions of steady boom motion, and the boom speed used (rad/s) for every sample."""
    v, a = derivatives(t, theta1, criteria.window_s)
    if theta1_dot is not None:
        v = theta1_dot
    dt = sample_period(t)
    moving = (np.abs(v) >= criteria.min_speed_rad_s) & (np.abs(a) <= criteria.max_accel_rad_s2)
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
            regions.extend(_split_by_speed(v, lo, hi, direction[i], criteria.max_speed_spread, min_len))
        i = j
    return regions, v


def _split_by_speed(v: np.ndarray, lo: int, hi: int, direction: int, spread: float, min_len: int) -> list[Region]:
    """Keep the parts of [lo, hi) whose speed stays within +-spread of the part's median."""
    seg = v[lo:hi]
    med = float(np.median(seg))
    ok = np.abs(seg - med) <= spread * abs(med)
    out: list[Region] = []
    k = 0
    while k < len(seg):
        if not ok[k]:
            k += 1
            continue
        m = k
        while m < len(seg) and ok[m]:
            m += 1
        if m - k >= min_len:
            out.append(Region(lo + k, lo + m, int(direction), float(np.mean(seg[k:m]))))
        k = m
    return out
