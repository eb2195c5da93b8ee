"""The quasi-static payload model (eq. 5.1-5.2), its calibration (Paper C) and the offline
payload estimate, with the pressure-based friction of Paper D (felfw.estimation.friction).

At constant boom speed the measured lift torque balances gravity and friction:

    tau1 = G1(theta, m) + tau_fr1                                   (eq. 5.1 + friction)

G1 is linear in the payload m: G1 = G1_tool(theta) + G1_boom(theta) + m r(theta), with
r = g (FM s1 + cx s12 + cy c12) for a payload at (cx, cy) in the tool frame. The boom part is
eq. 5.2's (M1 MX1, M1 MY1) columns; the tool's own mass properties come from the config
("the bucket COGs are correct", Paper C).

Methods:
  paper-c   boom COG calibrated from lifts with known payloads, no friction (Paper C).
  friction  paper-c + the pressure-based friction, and a constant cylinder-force bias when the
            calibration holds both lifting and lowering (it absorbs pressure-sensor offsets;
            with one direction only it cannot be told from the Coulomb term).
  moment    weighs by the difference of the two joints' torques, which does not
            depend on where the payload sits in the implement. Needs the tilt pressures.
            Eq. 3.15 row by row, with eq. 5.1's G1 and the tool's own gravity torque about
            its pivot M (the MX2, MY2 terms of eq. 5.1: G2 = g s12 M2MX2 + g c12 M2MY2):
                tau1 = A11 th1'' + A12 th2'' + C1 + G1 + Fr1
                tau2 = A21 th1'' + A22 th2'' + C2 + G2 + Fr2
            so G1 - G2 = g FM s1 M2 + g s1 M1MX1 + g c1 M1MY1: the payload's (MX2, MY2),
            its COG in the implement, cancels, and with M2 = M2_tool + m
                m = (tau1 - tau2 - (D1 - D2) - (Fr1 - Fr2) - g FM s1 M2_tool - boom) / (g FM s1 + dD/dm)
            (D the inertia and Coriolis torques, linear in m). A load whose COG lies 0.15 m
            further out changes G1 by ~5 % of the payload's torque; it changes tau1 - tau2 by
            nothing. The lift friction has, besides Paper D's terms, a Stribeck column
            (felfw.estimation.friction.stribeck_column): a slow lift runs at a few mm/s of rod
            speed, where seal friction rises above its Coulomb level.

The calibration fits the unknown columns by least squares; standard deviations are
heteroscedasticity- and autocorrelation-consistent (Newey-West, statsmodels), because the
residuals of a pressure signal sampled at 100 Hz are far from white.
"""

from __future__ import annotations

import math
from functools import lru_cache
from statistics import NormalDist
from dataclasses import dataclass, field, fields, replace
from typing import Sequence

import numpy as np

from felfw.errors import DataError
from felfw.estimation.friction import FRICTION_PARAMETERS, friction_columns, friction_terms, oil_viscosity_ratio, stribeck_column
from felfw.estimation.regressors import PayloadRegressors

from felfw.estimation.methods import DEFAULT_METHOD, METHODS  # noqa: F401  (the names live there)
# A tilt joint slower than this is taken as still (its friction is inside the static band).
TILT_STILL_RAD_S = math.radians(0.5)
# Relative ridge of the calibration fit (least_squares_hac).
CALIBRATION_RIDGE = 1e-6
# The tilt cylinder moves with the boom under self-levelling (dtheta2 = -dtheta1), so its
# pressure-proportional and viscous friction columns are nearly collinear with the lift's: only
# its Coulomb part is fitted. The dealer's calibration with ESL on (sim.dealer.payload_runs) left
# a tilt viscous column at -4.1e3 +- 2.9e4 N s/m, correlated -0.996 with the lift's: it carried
# nothing but its uncertainty, which made the online std 8.7 kg (0.7 % FS) wherever the tilt
# ran faster than the boom (the tractor pitching onto a slope)
TILT_FRICTION = ("coulomb_N",)
# Newey-West lag window, s: pressure oscillations and the sensors' filtering correlate
# residuals over a few tenths of a second.
HAC_WINDOW_S = 0.3
# The Stribeck column is fitted only when the calibration separates it from the other columns
# by this much (_independence). Measured on fleet machines of both loaders: calibrated at one
# speed 0.075-0.096, at three speeds 0.51-0.60.
STRIBECK_MIN_INDEPENDENCE = 0.25
# A chamber that cavitates holds the oil's vapour (air-release) pressure, a few kPa absolute: about
# -1 bar gauge under the atmosphere's 1.01 bar. The transducers measure gauge pressure from 0 bar
# (loaders.json range_bar [0, 400]), so there they read the bottom of their range, saturated,
# and their own offset no longer shows. On the fleet it happens in loaded lifts with ESL on: the
# tool's load overruns the tilt and the lift's priority flow starves its supply side (p2b,
# 0-75 % of a loaded lift's steady samples per machine), and in lowering (p1b). Gauge Pa.
CAVITATION_PRESSURE_PA = -1.0e5
# a reading within this of the range's bottom is saturated (Pa; a saturated output is the floor exactly)
SATURATION_TOLERANCE_PA = 1.0
# A reading at the floor counts as saturated where at least this share of the readings in a window
# of this length around it are (offline; online the pending window, quasi_static.window_saturation).
# Below it the floor readings are a chamber near the floor clipped by the transducer's noise: a
# mean reading 2 noise stds under the floor still leaves 2.3 % of the readings above it, so 97 %.
SATURATION_WINDOW_S = 0.3
SATURATION_MIN_SHARE = 0.97
# the reference cylinder transducers' noise (loaders.json sensors.cylinder_pressures.noise_std_bar),
# Pa: for callers without a config; PayloadRegressors.from_config takes the machine's own
READING_NOISE_PA = 0.5e5
CHAMBERS = ("p1a", "p1b", "p2a", "p2b")
# A chamber's saturated-offset column (QuasiStaticModel.floor_offsets) is fitted only when the
# calibration separates it from the other columns by this much (_independence), as the Stribeck column
FLOOR_OFFSET_MIN_INDEPENDENCE = 0.25


@dataclass(frozen=True)
class MotionSamples:
    """Samples of a motion, SI units: theta*_dot in rad/s, theta*_ddot in rad/s^2 (zero where
    unknown, e.g. online), pitch/roll of the tractor in rad."""

    theta1: np.ndarray
    theta2: np.ndarray
    p1a: np.ndarray
    p1b: np.ndarray
    p2a: np.ndarray
    p2b: np.ndarray
    theta1_dot: np.ndarray
    theta2_dot: np.ndarray
    theta1_ddot: np.ndarray
    theta2_ddot: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    temperature: np.ndarray  # oil, degC; NaN where not measured
    dt_s: float = 0.01  # sample period, for the HAC lag window

    def __len__(self) -> int:
        return int(np.size(self.theta1))

    def select(self, index) -> "MotionSamples":
        return replace(self, **{f.name: getattr(self, f.name)[index] for f in fields(self) if f.name != "dt_s"})

    @staticmethod
    def concat(parts: Sequence["MotionSamples"]) -> "MotionSamples":
        names = [f.name for f in fields(MotionSamples) if f.name != "dt_s"]
        return MotionSamples(**{n: np.concatenate([getattr(p, n) for p in parts]) for n in names}, dt_s=parts[0].dt_s)


@dataclass
class LiftCalibration:
    """Calibrated parameters of one method. theta/cov are in the order of names."""

    method: str
    names: list[str]
    theta: np.ndarray
    cov: np.ndarray
    directions: list[int]  # motion directions present in the calibration (+1 lift, -1 lower)
    rms_residual_Nm: float
    n_samples: int
    viscous: bool = True
    inertia: bool = True
    temperature_ref_degC: float | None = None  # mean oil temperature of the calibration, if measured
    extra: dict = field(default_factory=dict)
    stribeck: bool = False  # the lift friction's Stribeck column (files written before it: without)
    # the residual RMS of the lifting (+1) and of the lowering (-1) samples, N m: the online
    # estimator's noise prior for the motion it weighs (files written before it: the pooled one)
    rms_residual_by_direction_Nm: dict = field(default_factory=dict)
    # the residuals' long-run variance over their variance, per direction (samples): how many
    # samples count as one independent one, as the calibration's Newey-West window measures it
    correlation_samples_by_direction: dict = field(default_factory=dict)
    # the RMS of the calibration runs' mean residuals beyond what their noise explains, per
    # direction (N m): the model's run-to-run error, which no amount of averaging within one run removes
    run_bias_rms_by_direction_Nm: dict = field(default_factory=dict)

    def direction_rms_Nm(self, direction: int) -> float:
        return float(self.rms_residual_by_direction_Nm.get(direction, self.rms_residual_Nm))

    def as_dict(self) -> dict:
        return {
            "method": self.method,
            "parameters": {n: float(v) for n, v in zip(self.names, self.theta)},
            "covariance": [[float(x) for x in row] for row in self.cov],
            "directions": [int(d) for d in self.directions],
            "rms_residual_Nm": float(self.rms_residual_Nm),
            "n_samples": int(self.n_samples),
            "viscous": bool(self.viscous),
            "inertia": bool(self.inertia),
            "temperature_ref_degC": self.temperature_ref_degC,
            "stribeck": bool(self.stribeck),
            "rms_residual_by_direction_Nm": {int(d): float(v) for d, v in self.rms_residual_by_direction_Nm.items()},
            "correlation_samples_by_direction": {int(d): float(v) for d, v in self.correlation_samples_by_direction.items()},
            "run_bias_rms_by_direction_Nm": {int(d): float(v) for d, v in self.run_bias_rms_by_direction_Nm.items()},
        }

    @classmethod
    def from_dict(cls, d: dict, where: str) -> "LiftCalibration":
        try:
            names = list(d["parameters"])
            theta = np.array([float(d["parameters"][n]) for n in names])
            cov = np.array(d["covariance"], dtype=float).reshape(len(names), len(names))
            return cls(
                method=str(d["method"]),
                names=names,
                theta=theta,
                cov=cov,
                directions=[int(x) for x in d["directions"]],
                rms_residual_Nm=float(d["rms_residual_Nm"]),
                n_samples=int(d["n_samples"]),
                viscous=bool(d.get("viscous", True)),
                inertia=bool(d.get("inertia", True)),
                temperature_ref_degC=None if d.get("temperature_ref_degC") is None else float(d["temperature_ref_degC"]),
                stribeck=bool(d.get("stribeck", False)),
                rms_residual_by_direction_Nm={int(k): float(v) for k, v in (d.get("rms_residual_by_direction_Nm") or {}).items()},
                correlation_samples_by_direction={
                    int(k): float(v) for k, v in (d.get("correlation_samples_by_direction") or {}).items()},
                run_bias_rms_by_direction_Nm={int(k): float(v) for k, v in (d.get("run_bias_rms_by_direction_Nm") or {}).items()},
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise DataError(f"{where}: calibration of method {d.get('method', '?')!r} is malformed ({exc})") from None


@dataclass(frozen=True)
class PayloadEstimate:
    mass_kg: float
    std_kg: float
    n_samples: int
    direction: int
    rms_residual_Nm: float


class QuasiStaticModel:
    """Regressors of one method for one loader + implement."""

    def __init__(
        self,
        terms: PayloadRegressors,
        method: str = DEFAULT_METHOD,
        viscous: bool = True,
        inertia: bool = True,
        temperature_ref_degC: float | None = None,
        stribeck: bool | None = None,
        tilt_friction: Sequence[str] = TILT_FRICTION,
        floor_offsets: Sequence[str] = (),
    ) -> None:
        if method not in METHODS:
            raise DataError(f"unknown method {method!r} (expected one of {', '.join(METHODS)})")
        self.terms = terms
        self.method = method
        self.viscous = viscous and method != "paper-c"
        # Paper C is quasi-static; the others add eq. 3.15's inertia and Coriolis terms
        # (they matter in lowering, which decelerates through the whole stroke)
        self.inertia = inertia and method != "paper-c"
        self.temperature_ref_degC = temperature_ref_degC
        self.tilt_friction = tuple(tilt_friction)  # the moment method's tilt friction parameters
        # ... their places among the friction columns (friction_columns' order, viscous or not)
        self._tilt_keep = [i for i, p in enumerate(self._friction_names()) if p in self.tilt_friction]
        # the moment method's by default: its other errors are small enough for the slow lift's to show
        self.stribeck = (method == "moment") if stribeck is None else (stribeck and method != "paper-c")
        # the chambers whose transducer offset gets a column where their reading is saturated
        # (saturated_offset_columns); calibrate() keeps those its runs determine
        used = CHAMBERS if method == "moment" else CHAMBERS[:2]
        self.floor_offsets = tuple(c for c in floor_offsets if c in used) if method != "paper-c" else ()

    @classmethod
    def for_calibration(cls, terms: PayloadRegressors, cal: "LiftCalibration") -> "QuasiStaticModel":
        """The model a calibration was made with."""
        # a calibration written before the tilt's viscous column was dropped keeps it
        tilt = tuple(p for p in FRICTION_PARAMETERS if f"tilt_{p}" in cal.names) or TILT_FRICTION
        floor = tuple(c for c in CHAMBERS if f"{c}_offset_Pa" in cal.names)  # files written before them: none
        return cls(terms, cal.method, cal.viscous, cal.inertia, cal.temperature_ref_degC, cal.stribeck, tilt, floor)

    @classmethod
    def for_calibrating(cls, terms: PayloadRegressors, method: str) -> "QuasiStaticModel":
        """A method's model with every optional column calibrate() may keep."""
        return cls(terms, method, floor_offsets=CHAMBERS)

    def regression(self, s: MotionSamples, directions: Sequence[int], saturated: dict | None = None,
                   clipped: bool = False):
        """(y, X, r) with y = X theta_cal + m r + e: y the measured torque minus the empty
        tool's gravity (N m), X the calibrated columns, r the payload regressor (N m/kg).
        saturated: which chamber readings are saturated (window_saturation, online), else
        saturation(s) decides. clipped: s are a run's consecutive readings, whose clipped ones
        stand for their window's mean below the floor (run_readings; calibrate and estimate;
        online the caller's window_saturation does it; felfw.identify reads a run's samples so
        before it averages them into windows, and weighs those with regression_read)."""
        t = self.terms
        if saturated is None:  # offline: saturated and clipped readings from the run's windows
            if clipped:
                s, floor = run_readings(s, t.pressure_floor_Pa, t.pressure_noise_Pa)
            else:
                floor = saturation(s, t.pressure_floor_Pa)
        else:  # online: the caller's (window_saturation, which gives the clipped readings too)
            floor = saturated
        return self.regression_read(read_pressures(s, floor), directions, floor)

    def regression_read(self, s: MotionSamples, directions: Sequence[int], saturated: dict):
        """regression() of samples whose pressures are read already (read_pressures: the
        saturated ones at the cavitation pressure, the clipped ones unclipped). saturated: per
        chamber, whether each sample's reading was saturated, or (felfw.identify's window
        means) the share of a window's readings that was: the saturated-offset columns are
        linear in it."""
        t = self.terms
        phi = t.gravity_columns(s.theta1, s.theta2, s.pitch, s.roll)
        y = t.lift_torque(s.theta1, s.p1a, s.p1b) - t.tool_gravity(phi)
        r = t.payload_regressor(phi)
        if self.inertia:
            d1, d2, d1_kg, d2_kg = t.dynamic_torques(s.theta2, s.theta1_dot, s.theta2_dot, s.theta1_ddot, s.theta2_ddot)
            y, r = y - d1, r + d1_kg
        if self.method == "moment":
            y = y - (t.tilt_torque(s.theta2, s.p2a, s.p2b) - t.tool_gravity_tool(phi))
            r = r - t.payload_regressor_tool(phi)
            if self.inertia:
                y, r = y + d2, r - d2_kg
        X = self._columns(s, phi, directions)
        if self.floor_offsets:
            X = np.concatenate([X, self.saturated_offset_columns(s, saturated)], axis=-1)
        return y, X, r

    def regression_one(self, theta1, theta2, p1a, p1b, p2a, p2b, theta1_dot, theta2_dot, theta1_ddot, theta2_ddot,
                       pitch, roll, temperature, directions: Sequence[int], saturated: dict | None = None):
        """regression() of one sample given as floats (MotionSamples' fields), saturated as the
        online caller's window_saturation gives it (None or {}: nothing saturated): (y, X, r)
        with X a list of floats. The online estimator's every steady tick: the same arithmetic
        in the same order as regression() on one sample (the same bits,
        tests/payload/test_one_sample.py), without the 14-field MotionSamples, the one-sample
        arrays and their concatenation (~20 numpy calls a tick, each cold in the 100 Hz loop)."""
        t = self.terms
        if saturated:  # read_pressures
            p1a, p1b, p2a, p2b = (CAVITATION_PRESSURE_PA if saturated.get(c) else p
                                  for c, p in zip(CHAMBERS, (p1a, p1b, p2a, p2b)))
        phi = t.gravity_columns_one(theta1, theta2, pitch, roll)
        g_tool, r, g_tool_tool, r_tool = t.gravity_weightings(phi)
        tau1, lever1 = t.lift_torque_and_arm(theta1, p1a, p1b)
        y = tau1 - g_tool
        X = [phi[3], phi[4]]  # boom_regressors
        if self.method == "paper-c":
            return y, X, r
        if self.inertia:
            d1, d2, d1_kg, d2_kg = t.dynamic_torques(theta2, theta1_dot, theta2_dot, theta1_ddot, theta2_ddot)
            y, r = y - d1, r + d1_kg
        # _columns
        if len(set(directions)) > 1:
            X.append(lever1)
        visc = oil_viscosity_ratio(temperature, self.temperature_ref_degC) if self.viscous else None
        X += friction_terms(lever1, t.lift.area_a * p1a, t.lift.area_b * p1b, theta1_dot, visc)
        if self.stribeck:
            X.append(stribeck_column(lever1, theta1_dot))
        if self.method == "moment":
            tau2, lever2 = t.tilt_torque_and_arm(theta2, p2a, p2b)
            y = y - (tau2 - g_tool_tool)
            r = r - r_tool
            if self.inertia:
                y, r = y + d2, r - d2_kg
            X.append(-lever2)
            tilt = friction_terms(lever2, t.tilt.area_a * p2a, t.tilt.area_b * p2b, theta2_dot, visc, TILT_STILL_RAD_S)
            for i in self._tilt_keep:  # a loop, not a comprehension: no code object of its own to touch a tick
                X.append(-tilt[i])
        for c in self.floor_offsets:  # saturated_offset_columns, at the levers above
            sat = saturated.get(c, False) if saturated else False
            if c in ("p1a", "p1b"):
                dy = t.force_per_Pa[c] * lever1  # lift_torque(theta1, ...) of 1 Pa in c
            else:  # minus tilt_torque(theta2, ...) of 1 Pa in c, whose lever is -lever2
                dy = -(t.force_per_Pa[c] * -lever2)
            X.append(-dy * sat)
        return y, X, r

    def saturated_offset_columns(self, s: MotionSamples, floor: dict) -> np.ndarray:
        """The columns (N m/Pa) of floor_offsets: -dy/dp_c where chamber c's reading is saturated.

        Where a transducer reads, its offset o_c adds dy/dp_c o_c to y, which the force-bias
        (and, with one direction, Coulomb) columns take up as a constant. Where it is saturated
        the reading stands for the cavitation pressure (read_pressure) and carries no offset, so
        the bias columns over-correct by dy/dp_c o_c: this column, with parameter o_c (Pa, plus
        whatever the true cavitation pressure differs from CAVITATION_PRESSURE_PA), takes it back.
        dy/dp_c = n A_c dl/dtheta (the lift's, eq. 3.7 and loaders.md f1) and, for the moment
        method, minus the tilt's."""
        t = self.terms
        cols = []
        for c in self.floor_offsets:
            sat = floor.get(c, False)
            if c in ("p1a", "p1b"):
                dy = t.lift_torque(s.theta1, 1.0, 0.0) if c == "p1a" else t.lift_torque(s.theta1, 0.0, 1.0)
            else:
                dy = -(t.tilt_torque(s.theta2, 1.0, 0.0) if c == "p2a" else t.tilt_torque(s.theta2, 0.0, 1.0))
            cols.append(-dy * sat)
        if np.ndim(s.theta1) == 0:
            return np.array(cols, dtype=float)
        return np.stack(np.broadcast_arrays(*cols), axis=-1).astype(float)

    def _friction_names(self) -> list[str]:
        return list(FRICTION_PARAMETERS if self.viscous else FRICTION_PARAMETERS[:-1])

    def column_names(self, directions: Sequence[int]) -> list[str]:
        names = ["M1MX1_kgm", "M1MY1_kgm"]
        if self.method == "paper-c":
            return names
        if len(set(directions)) > 1:
            names.append("lift_force_bias_N")
        fr = self._friction_names()
        names += [f"lift_{p}" for p in fr]
        if self.stribeck:
            names.append("lift_stribeck_N")
        if self.method == "moment":
            names += ["tilt_force_bias_N"] + [f"tilt_{p}" for p in fr if p in self.tilt_friction]
        return names + [f"{c}_offset_Pa" for c in self.floor_offsets]

    def _columns(self, s: MotionSamples, phi, directions: Sequence[int]) -> np.ndarray:
        t = self.terms
        cols = [t.boom_regressors(phi)]
        if self.method != "paper-c":
            lever1 = t.lift_lever_arm(s.theta1)
            if len(set(directions)) > 1:
                cols.append(np.asarray(lever1)[..., None])
            visc = oil_viscosity_ratio(s.temperature, self.temperature_ref_degC) if self.viscous else None
            cols.append(friction_columns(lever1, t.lift.area_a * s.p1a, t.lift.area_b * s.p1b, s.theta1_dot, visc))
            if self.stribeck:
                cols.append(np.asarray(stribeck_column(lever1, s.theta1_dot))[..., None])
            if self.method == "moment":
                lever2 = t.tilt_lever_arm(s.theta2)
                cols.append(-np.asarray(lever2)[..., None])  # tilt pressure offsets seen through h2
                tilt = -friction_columns(
                    lever2, t.tilt.area_a * s.p2a, t.tilt.area_b * s.p2b, s.theta2_dot, visc, TILT_STILL_RAD_S
                )
                cols.append(tilt[..., self._tilt_keep])
        return np.concatenate(cols, axis=-1)  # (N, k) for arrays, (k,) for one sample


def saturation(s: MotionSamples, floor_Pa: float | None) -> dict:
    """{chamber: True where its reading sits at the bottom of the transducer's range (floor_Pa,
    gauge Pa)}, for arrays or one sample; {} where the floor is unknown or nothing is saturated."""
    if floor_Pa is None:
        return {}
    # at the floor, not below it: a transducer that reports below its range reads that pressure
    if np.ndim(s.p1a) == 0:  # one sample (online): plain floats
        sat = {c: abs(getattr(s, c) - floor_Pa) <= SATURATION_TOLERANCE_PA for c in CHAMBERS}
        return sat if any(sat.values()) else {}
    at_floor = {c: np.abs(np.asarray(getattr(s, c)) - floor_Pa) <= SATURATION_TOLERANCE_PA for c in CHAMBERS}
    # persistently: a chamber whose reading sits 2 noise stds (0.5 bar, loaders.json) above the
    # floor clips 2 % of its samples by noise alone, and those are readings, not cavitation
    sat = {}
    for c, m in at_floor.items():
        count, length = _window_counts(m, s.dt_s)
        sat[c] = m & (count >= SATURATION_MIN_SHARE * length)
    return sat if any(m.any() for m in sat.values()) else {}


def _window_counts(at: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """For each sample of a run, how many readings of its centred SATURATION_WINDOW_S window are
    at the floor (at: bool per sample), and how many readings the window holds (fewer at the
    ends)."""
    half = max(1, int(round(SATURATION_WINDOW_S / 2.0 / dt_s)))
    n = len(at)
    i = np.arange(n)
    lo, hi = np.maximum(i - half, 0), np.minimum(i + half + 1, n)
    cumulative = np.concatenate(([0], np.cumsum(at)))
    return cumulative[hi] - cumulative[lo], hi - lo


@lru_cache(maxsize=256)
def clipped_reading_Pa(share_at_floor: float, floor_Pa: float, noise_Pa: float | None = None) -> float:
    """What a reading clipped at the floor stands for where a share of its window is: the mean
    of a normal reading (std noise_Pa, the transducer's; None: READING_NOISE_PA) below the floor, E[x | x < floor], its mean put
    where that share of it lies below the floor (mu = floor - s z0, Phi(z0) = share): floor -
    s (z0 + phi(z0) / share). At face value (the floor) it reads high: by 0.4 bar at half the
    readings clipped, 0.8 at 95 %. Gauge Pa."""
    z0 = _NORMAL.inv_cdf(min(max(share_at_floor, 1e-6), 1.0 - 1e-6))
    noise = READING_NOISE_PA if noise_Pa is None else noise_Pa
    return floor_Pa - noise * (z0 + _NORMAL.pdf(z0) / share_at_floor)


_NORMAL = NormalDist()


def unclip(s: MotionSamples, floor_Pa: float | None, noise_Pa: float | None = None) -> MotionSamples:
    """Offline: every reading at the floor where less than SATURATION_MIN_SHARE of its 0.3 s
    window is (not saturated: a chamber near the floor, clipped by noise) as clipped_reading_Pa
    of its window's share."""
    if floor_Pa is None or np.ndim(s.p1a) == 0:
        return s
    new = {}
    for c in CHAMBERS:
        p = np.asarray(getattr(s, c), dtype=float)
        at = np.abs(p - floor_Pa) <= SATURATION_TOLERANCE_PA
        if not at.any():
            continue
        count, length = _window_counts(at, s.dt_s)
        share = count / length
        clipped = at & (share < SATURATION_MIN_SHARE)
        if clipped.any():
            q = p.copy()
            q[clipped] = [clipped_reading_Pa(float(v), floor_Pa, noise_Pa) for v in share[clipped]]
            new[c] = q
    return replace(s, **new) if new else s


def window_saturation(window: Sequence[Sequence[float]], floor_Pa: float | None,
                      before: Sequence[Sequence[float]] = (), noise_Pa: float | None = None) -> tuple[dict, dict]:
    """Online, for window[0], the sample weighed, whose window holds its chamber readings (p1a,
    p1b, p2a, p2b, Pa) and those of the samples after it, and before those of the samples
    before it: ({chamber: saturated}, {chamber: the clipped reading's stand-in}), as offline: a
    reading at the floor is saturated where SATURATION_MIN_SHARE of the readings are, else
    clipped (clipped_reading_Pa). ({}, {}) when no chamber is at the floor."""
    if floor_Pa is None:
        return {}, {}
    p1a, p1b, p2a, p2b = first = window[0]  # CHAMBERS
    tol = SATURATION_TOLERANCE_PA
    if not (abs(p1a - floor_Pa) <= tol or abs(p1b - floor_Pa) <= tol or abs(p2a - floor_Pa) <= tol
            or abs(p2b - floor_Pa) <= tol):  # the usual case (every steady tick): no chamber at the floor
        return {}, {}
    at = [abs(p - floor_Pa) <= tol for p in first]
    sat, clipped = {}, {}
    for j, c in enumerate(CHAMBERS):
        if not at[j]:
            continue
        at_floor = sum(abs(w[j] - floor_Pa) <= SATURATION_TOLERANCE_PA for w in window)
        at_floor += sum(abs(w[j] - floor_Pa) <= SATURATION_TOLERANCE_PA for w in before)
        share = at_floor / (len(window) + len(before))
        if share >= SATURATION_MIN_SHARE:
            sat[c] = True
        else:
            clipped[c] = clipped_reading_Pa(share, floor_Pa, noise_Pa)
    return sat, clipped


def saturation_band_std_Pa(cal: "LiftCalibration", floor_Pa: float | None) -> np.ndarray:
    """Per calibrated parameter: the std (Pa) of the pressure behind a saturated reading, for
    the saturated-offset columns (zero for the others). A saturated reading says only that
    p_c + o_c <= floor: the chamber holds anywhere from the cavitation pressure to floor - o_c
    (e.g. -1 to +1.4 bar under a transducer reading 2.4 bar low), and it was taken as the
    cavitation pressure. Uniform over that band: its width / sqrt(12). An error that lasts as
    long as the chamber cavitates: the estimate's std carries it like the run-to-run error."""
    out = np.zeros(len(cal.theta))
    if floor_Pa is None:
        return out
    for i, n in enumerate(cal.names):
        if n.endswith("_offset_Pa"):  # its parameter is o_c (plus the cavitation pressure's own error)
            out[i] = max(0.0, floor_Pa - float(cal.theta[i]) - CAVITATION_PRESSURE_PA) / math.sqrt(12.0)
    return out


def run_readings(s: MotionSamples, floor_Pa: float | None, noise_Pa: float | None = None) -> tuple[MotionSamples, dict]:
    """Offline, a run's consecutive readings as the payload model takes them: (s with its
    clipped readings unclipped, which readings are saturated), both judged on the readings as
    logged (unclip moves the clipped ones off the floor)."""
    return unclip(s, floor_Pa, noise_Pa), saturation(s, floor_Pa)


def read_pressures(s: MotionSamples, saturated: dict) -> MotionSamples:
    """s with every saturated chamber reading taken as the cavitation pressure (read_pressure)."""
    if not saturated:
        return s
    return replace(s, **{c: read_pressure(getattr(s, c), sat) for c, sat in saturated.items()})


def read_pressure(p, saturated):
    """A chamber pressure reading, Pa, with the saturated ones taken as the cavitation pressure:
    below its range's bottom a chamber can only be cavitating (CAVITATION_PRESSURE_PA)."""
    if np.ndim(p) == 0:
        return CAVITATION_PRESSURE_PA if saturated else p
    return np.where(saturated, CAVITATION_PRESSURE_PA, p)


def unit_rms(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A with every column scaled to unit RMS, the scales); an all-zero column keeps scale 1."""
    scale = np.sqrt(np.mean(A * A, axis=0))
    scale[scale == 0] = 1.0
    return A / scale, scale


def _hac_lags(dt_s: float) -> int:
    return max(1, int(round(HAC_WINDOW_S / dt_s)))


def least_squares_hac(y: np.ndarray, X: np.ndarray, maxlags: int, ridge: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(beta, cov, residuals) of y = X beta + e with a Newey-West (HAC) covariance.

    Columns are scaled to unit RMS first, so that a relative ridge (Tikhonov) term treats each
    parameter alike whatever its unit: ridge * n on the diagonal of X'X. A small ridge only
    settles the directions the data barely determine (near-collinear friction columns) and
    leaves the well-determined ones as they are.
    """
    from statsmodels.stats.sandwich_covariance import S_hac_simple  # here: the firmware's start imports this module

    n, k = X.shape
    Xs, scale = unit_rms(X)
    bread = np.linalg.pinv(Xs.T @ Xs + ridge * n * np.eye(k))
    beta_s = bread @ (Xs.T @ y)
    resid = y - Xs @ beta_s
    meat = S_hac_simple(Xs * resid[:, None], nlags=maxlags)  # sum over samples, Bartlett weights
    cov_s = bread @ meat @ bread
    return beta_s / scale, cov_s / np.outer(scale, scale), resid


def _independence(X: np.ndarray, j: int) -> float:
    """The share of column j (unit RMS) that the other columns cannot represent: the relative
    norm of its least-squares residual on them (0: in their span, 1: orthogonal to them)."""
    Xs = unit_rms(X)[0]
    rest = np.delete(Xs, j, axis=1)
    c = Xs[:, j]
    coef, *_ = np.linalg.lstsq(rest, c, rcond=None)
    return float(np.linalg.norm(c - rest @ coef) / max(np.linalg.norm(c), 1e-300))


def calibrate(
    model: QuasiStaticModel, motions: Sequence[MotionSamples], payloads_kg: Sequence[float], directions: Sequence[Sequence[int]]
) -> LiftCalibration:
    """Fit the method's unknown columns to calibration motions with known payloads (Paper C).

    motions: constant-velocity samples of each calibration run; directions: the motion
    directions of each run's samples (the union decides whether the bias column exists).
    """
    if not motions:
        raise DataError("calibration: no constant-velocity motion in the calibration runs")
    dirs = sorted({int(d) for ds in directions for d in ds})
    temps = np.concatenate([np.atleast_1d(s.temperature) for s in motions])
    if model.viscous and model.temperature_ref_degC is None and np.isfinite(temps).all():
        model.temperature_ref_degC = float(np.mean(temps))
    ys, Xs, motion_dirs = [], [], []
    for s, m, ds in zip(motions, payloads_kg, directions):
        y, X, r = model.regression(s, dirs, clipped=True)
        ys.append(y - m * r)
        Xs.append(X)
        motion_dirs.append(np.full(len(y), int(ds[0]) if len(set(ds)) == 1 else 0))
    y, X, sample_dir = np.concatenate(ys), np.concatenate(Xs), np.concatenate(motion_dirs)
    names = model.column_names(dirs)
    if model.stribeck and _independence(X, names.index("lift_stribeck_N")) < STRIBECK_MIN_INDEPENDENCE:
        # the calibration ran at one speed: the column is the Coulomb one again, and fitting it
        # would only extrapolate noise to the speeds it did not run at
        model.stribeck = False
        X, names = _without(X, names, "lift_stribeck_N")
    for c in model.floor_offsets:
        # no saturated reading of c (a zero column), or only where another column already
        # is (p1b saturated through every lowering: the bias and Coulomb columns' difference)
        if _independence(X, names.index(f"{c}_offset_Pa")) < FLOOR_OFFSET_MIN_INDEPENDENCE:
            X, names = _without(X, names, f"{c}_offset_Pa")
    model.floor_offsets = tuple(c for c in model.floor_offsets if f"{c}_offset_Pa" in names)
    if len(y) <= 3 * len(names):
        raise DataError(f"calibration: {len(y)} constant-velocity samples are too few for {len(names)} parameters")
    lags = _hac_lags(motions[0].dt_s)
    beta, cov, resid = least_squares_hac(y, X, lags, CALIBRATION_RIDGE)
    rank = int(np.linalg.matrix_rank(unit_rms(X)[0], tol=1e-8 * math.sqrt(len(y))))
    extra = {"rank": rank} if rank < len(names) else {}
    # per direction: a loaded slow lowering's stick-slip leaves residuals ~4x a lift's (RL-80,
    # three-speed dealer calibration: 2.0 kN m RMS against 0.4-0.7), and the pooled RMS they
    # inflate would be the online estimator's noise prior for a lift (felfw.estimation.online)
    by_dir = {d: float(np.sqrt(np.mean(resid[sample_dir == d] ** 2))) for d in dirs if np.any(sample_dir == d)}
    bounds = np.cumsum([0] + [len(m) for m in motions])
    segments = [(resid[a:b], int(sample_dir[a])) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    corr = {d: correlation_samples([e for e, sd in segments if sd == d], lags) for d in by_dir}
    bias = {d: run_bias_rms([e for e, sd in segments if sd == d], corr[d]) for d in by_dir}
    return LiftCalibration(
        model.method, names, beta, cov, dirs, float(np.sqrt(np.mean(resid**2))), len(y), model.viscous, model.inertia,
        model.temperature_ref_degC, extra, model.stribeck, by_dir, corr, bias,
    )


def _without(X: np.ndarray, names: list[str], name: str) -> tuple[np.ndarray, list[str]]:
    keep = [i for i, n in enumerate(names) if n != name]
    return X[:, keep], [names[i] for i in keep]


def run_bias_rms(segments: Sequence[np.ndarray], correlation: float) -> float:
    """The RMS of the segments' mean residuals less the part their noise explains (each mean's
    noise variance: variance x correlation samples / n), N m; 0 where noise explains it all."""
    if not segments:
        return 0.0
    means = np.array([float(np.mean(e)) for e in segments])
    noise = np.array([float(np.var(e)) * correlation / len(e) for e in segments])
    return float(np.sqrt(max(0.0, float(np.mean(means**2 - noise)))))


def correlation_samples(segments: Sequence[np.ndarray], maxlags: int) -> float:
    """The long-run variance of residual segments over their variance (>= 1): Newey-West's
    Bartlett-weighted autocovariances up to maxlags (as least_squares_hac), pooled over the
    segments. 1 for white residuals; n for residuals that move in blocks of n samples."""
    from statsmodels.stats.sandwich_covariance import S_hac_simple  # as least_squares_hac (not at the firmware's start)

    num = den = 0.0
    for e in segments:
        e0 = e - np.mean(e)
        num += float(S_hac_simple(e0, nlags=maxlags)[0, 0])
        den += float(e0 @ e0)
    return max(1.0, num / den) if den > 0 else 1.0


def estimate(model: QuasiStaticModel, s: MotionSamples, cal: LiftCalibration, direction: int) -> PayloadEstimate:
    """The payload (kg) of one run's constant-velocity samples, with its standard deviation:
    the sampling part (Newey-West) and the calibration's own uncertainty, propagated."""
    if cal.method != model.method:
        raise DataError(f"calibration is for method {cal.method}, not {model.method}")
    if model.method != "paper-c" and direction not in cal.directions:
        motion = "lifting" if direction > 0 else "lowering"
        raise DataError(
            f"method {model.method}: the calibration holds no {motion} runs, so its friction cannot be applied to {motion}"
        )
    y, X, r = model.regression(s, cal.directions, clipped=True)
    if X.shape[1] != len(cal.theta):
        raise DataError(f"calibration has {len(cal.theta)} parameters, method {model.method} needs {X.shape[1]}")
    y = y - X @ cal.theta
    (m,), cov, resid = least_squares_hac(y, r[:, None], _hac_lags(s.dt_s))
    grad = -(r @ X) / (r @ r)  # dm/dtheta_cal
    var = float(cov[0, 0]) + float(grad @ cal.cov @ grad)
    # the pressure behind the saturated readings, unknown within its band (X's saturated-offset
    # columns are -dy/dp_c where c is saturated: dm/dp_c = grad there)
    var += float(np.sum((grad * saturation_band_std_Pa(cal, model.terms.pressure_floor_Pa)) ** 2))
    return PayloadEstimate(float(m), math.sqrt(max(var, 0.0)), len(s), direction, float(np.sqrt(np.mean(resid**2))))
