"""The commercial baseline: linear interpolation between two pressure-vs-angle curves.

Commercial weighers record, during calibration, the lift cylinder's pressure against the boom
angle twice: once with the implement empty and once with a known load. A later lift is
weighed by where its pressure falls between the two curves at the same angle:

    m = m_ref (p(theta1) - p_empty(theta1)) / (p_ref(theta1) - p_empty(theta1))

averaged over the lift. It is exact when speed, tool angle and payload position match the
calibration lifts, and that is the weakness Paper C shows: nothing else is modelled.

The "pressure" here is the lift cylinders' effective piston pressure p1a - p1b A1b/A1a (Pa),
i.e. the net force per piston area, which is what a two-sensor commercial kit uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from felfw.errors import DataError

BIN_RAD = math.radians(1.0)  # the recorded curves are binned medians, one per degree of boom angle


def effective_pressure(p1a, p1b, area_ratio: float):
    """p1a - p1b A1b/A1a, Pa."""
    return p1a - area_ratio * p1b


def binned_curve(theta1: np.ndarray, pressure: np.ndarray, bin_rad: float = BIN_RAD) -> tuple[np.ndarray, np.ndarray]:
    """Median pressure per angle bin: (bin centres rad, pressures Pa), bins with >= 3 samples."""
    idx = np.floor(theta1 / bin_rad).astype(int)
    centres, values = [], []
    for k in np.unique(idx):
        sel = idx == k
        if sel.sum() >= 3:
            centres.append(float(np.mean(theta1[sel])))
            values.append(float(np.median(pressure[sel])))
    return np.array(centres), np.array(values)


@dataclass
class InterpolationBaseline:
    """Two pressure-vs-angle curves and the load the second was recorded with."""

    empty_theta1: np.ndarray
    empty_pressure_Pa: np.ndarray
    loaded_theta1: np.ndarray
    loaded_pressure_Pa: np.ndarray
    loaded_kg: float
    area_ratio: float  # A1b / A1a
    direction: int = 1  # the curves' motion direction (+1 lifting)

    @classmethod
    def record(cls, empty: tuple[np.ndarray, np.ndarray], loaded: tuple[np.ndarray, np.ndarray], loaded_kg: float, area_ratio: float, direction: int = 1):
        """empty/loaded: (theta1, effective pressure) samples of one lift each."""
        if not loaded_kg > 0:
            raise DataError("interpolation baseline: the loaded calibration run needs a payload > 0 kg")
        e = binned_curve(*empty)
        lo = binned_curve(*loaded)
        if len(e[0]) < 2 or len(lo[0]) < 2:
            raise DataError("interpolation baseline: the empty and loaded lifts each need >= 2 deg of steady motion")
        return cls(e[0], e[1], lo[0], lo[1], float(loaded_kg), float(area_ratio), int(direction))

    def estimate(self, theta1: np.ndarray, pressure: np.ndarray) -> tuple[float, float, int]:
        """(mass kg, std kg, samples used): only samples inside both curves' angle span count
        (extrapolating a curve is what the method cannot do). std: spread of the per-sample
        estimates over the effective number of independent samples (one per angle bin)."""
        lo = max(self.empty_theta1[0], self.loaded_theta1[0])
        hi = min(self.empty_theta1[-1], self.loaded_theta1[-1])
        inside = (theta1 >= lo) & (theta1 <= hi)
        if inside.sum() < 3:
            raise DataError(
                f"interpolation baseline: the run's boom angles do not overlap the calibration curves "
                f"({math.degrees(lo):.0f}..{math.degrees(hi):.0f} deg)"
            )
        th, p = theta1[inside], pressure[inside]
        p0 = np.interp(th, self.empty_theta1, self.empty_pressure_Pa)
        p1 = np.interp(th, self.loaded_theta1, self.loaded_pressure_Pa)
        each = self.loaded_kg * (p - p0) / (p1 - p0)
        m = float(np.mean(each))
        n_eff = max(1.0, (th.max() - th.min()) / BIN_RAD)
        return m, float(np.std(each) / math.sqrt(n_eff)), int(inside.sum())

    def as_dict(self) -> dict:
        return {
            "empty": {"theta1_rad": self.empty_theta1.tolist(), "pressure_Pa": self.empty_pressure_Pa.tolist()},
            "loaded": {"theta1_rad": self.loaded_theta1.tolist(), "pressure_Pa": self.loaded_pressure_Pa.tolist()},
            "loaded_kg": self.loaded_kg,
            "area_ratio": self.area_ratio,
            "direction": self.direction,
        }

    @classmethod
    def from_dict(cls, d: dict, where: str) -> "InterpolationBaseline":
        try:
            return cls(
                np.array(d["empty"]["theta1_rad"], float),
                np.array(d["empty"]["pressure_Pa"], float),
                np.array(d["loaded"]["theta1_rad"], float),
                np.array(d["loaded"]["pressure_Pa"], float),
                float(d["loaded_kg"]),
                float(d["area_ratio"]),
                int(d.get("direction", 1)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise DataError(f"{where}: interpolation baseline is malformed ({exc})") from None
