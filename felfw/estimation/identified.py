"""The identified payload model: the declared quasi-static model (eq. 5.1-5.2 with the payload
method's friction, felfw.estimation.quasi_static) plus what `felfw identify` added to it (library
families and discovered terms), with its parameters, their covariance and the sensor
corrections, as one object the firmware evaluates. Pure numpy: no I/O (the YAML file is
felfw.estimation.identified_file), no statsmodels.

The model, in the lift torque at the boom joint (N m), on the corrected signals:

    y = X theta + sum_c Z_c beta_c + m (r + sum_c W_c beta_c) + e

y the measured torque less the empty implement's gravity, X the declared columns, r the
payload regressor, and per added effect c its payload-free columns Z_c and payload-proportional
columns W_c (felfw.identify.library documents each family's physics). A *correction* family is
an error of a measured signal (angle zero and gain, an unmeasured slope, a channel delay): its
parameters correct the signals before the model is evaluated.

Offline (`felfw payload estimate --calibration model.yaml`), ``estimate`` weighs a run's steady
samples with the full parameter covariance propagated. Online, ``regression`` has the
signature of QuasiStaticModel.regression and ``calibration`` is a LiftCalibration, so
felfw.estimation.online.OnlinePayloadEstimator runs the identified model unchanged; there the
corrections that need a history (a delay) must come from the drivers (the sensor corrections
applied upstream as a machine config layer: ``apply_sensor_corrections=False``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from felfw.errors import DataError
from felfw.estimation.friction import friction_columns, oil_viscosity_ratio
from felfw.estimation.identified_terms import BASE, Term
from felfw.estimation.quasi_static import (
    CHAMBERS,
    HAC_WINDOW_S,
    LiftCalibration,
    MotionSamples,
    PayloadEstimate,
    QuasiStaticModel,
    run_readings,
)
from felfw.estimation.regressors import PayloadRegressors

FORMAT = "felfw/identified-model/v1"
DISCOVERED = "discovered"


# -- the physics of each family, evaluated on (corrected) samples ------------------------------
def lift_forces(terms: PayloadRegressors, s: MotionSamples):
    """(dl1/dtheta1 (m/rad), n p1a A1a (N), n p1b A1b (N))."""
    return terms.lift_lever_arm(s.theta1), terms.lift.area_a * s.p1a, terms.lift.area_b * s.p1b


def _friction(terms, qs, s, ref):
    """The lift friction columns (coulomb, mu_a, mu_b, viscous), the viscous part scaled as the
    declared model scales it (the oil viscosity prior when it has one)."""
    lever, fa, fb = lift_forces(terms, s)
    return friction_columns(lever, fa, fb, s.theta1_dot, oil_viscosity_ratio(s.temperature, qs.temperature_ref_degC))


def _inertia(terms, qs, s, ref):
    d1, d2, d1_kg, d2_kg = terms.dynamic_torques(s.theta2, s.theta1_dot, s.theta2_dot, s.theta1_ddot, s.theta2_ddot)
    if qs.method == "moment":  # the moment method's torque is tau1 - tau2
        d1, d1_kg = d1 - d2, d1_kg - d2_kg
    return np.asarray(d1, dtype=float)[:, None], np.asarray(d1_kg, dtype=float)[:, None]


def _boom_cog(terms, qs, s, ref):
    """MX1 and MY1 of a boom mass growing with the stroke x1: x1 g s1 and x1 g c1 (eq. 5.2's
    boom columns times x1; chapter 5: MX1(x1), MY1(x1))."""
    x1 = terms.lift.position(s.theta1)
    phi = terms.gravity_columns(s.theta1, s.theta2, s.pitch, s.roll)
    return np.stack([x1 * phi[3], x1 * phi[4]], axis=-1), None


def _payload_cog(terms, qs, s, ref):
    """The payload sits (dx, dy) in the tool frame away from the configured payload_cog_m: its
    gravity torque per kg gains g (dx s12 + dy c12) (eq. 5.2's M2 MX2, M2 MY2 columns)."""
    phi = terms.gravity_columns(s.theta1, s.theta2, s.pitch, s.roll)
    W = np.stack([phi[1], phi[2]], axis=-1)
    return np.zeros_like(W), W


def _pressure_offset(terms, qs, s, ref):
    lever, _, _ = lift_forces(terms, s)
    return np.asarray(lever, dtype=float)[:, None], None


def _pressure_gain(terms, qs, s, ref):
    lever, fa, fb = lift_forces(terms, s)
    return np.stack([lever * fa, -lever * fb], axis=-1), None


def _temperature(terms, qs, s, ref):
    """The ISO VG 46 viscosity law's first-order expansion in its slope plus a Coulomb slope
    (felfw.identify.library.Temperature)."""
    lever, fa, fb = lift_forces(terms, s)
    fc = friction_columns(lever, fa, fb, s.theta1_dot, 1.0)
    ref = ref or 0.0
    dT = np.where(np.isfinite(s.temperature), s.temperature - ref, 0.0)
    ratio = oil_viscosity_ratio(s.temperature, ref)
    return np.stack([fc[:, 0] * dT, fc[:, 3] * (ratio - 1.0), fc[:, 3] * dT * ratio], axis=-1), None


def shifted(s: MotionSamples, t: np.ndarray, delay_s: float) -> MotionSamples:
    """The angle signals (and their derivatives) delay_s later than measured: theta(t - delay_s),
    to line them up with pressures that lag them by delay_s (linear interpolation, ends held)."""
    if delay_s == 0.0:
        return s
    tq = t - delay_s
    f = {n: np.interp(tq, t, getattr(s, n)) for n in ("theta1", "theta2", "theta1_dot", "theta2_dot", "theta1_ddot", "theta2_ddot")}
    return replace(s, **f)


def _angle_offset(s, t, p):
    return replace(s, theta1=s.theta1 - p[0], theta2=s.theta2 - p[1])


def _angle_gain(s, t, p):
    # the sensor reads truth x (1 + g): speeds and accelerations scale with it
    g1, g2 = 1.0 + p[0], 1.0 + p[1]
    return replace(s, theta1=s.theta1 / g1, theta1_dot=s.theta1_dot / g1, theta1_ddot=s.theta1_ddot / g1,
                   theta2=s.theta2 / g2, theta2_dot=s.theta2_dot / g2, theta2_ddot=s.theta2_ddot / g2)


def _ground(s, t, p):
    return replace(s, pitch=s.pitch + p[0])


def _delay(s, t, p):
    if t is None:
        raise ValueError("a delay correction needs the samples' times")
    return shifted(s, t, float(p[0]))


Columns = Callable[..., tuple[np.ndarray, "np.ndarray | None"]]


@dataclass(frozen=True)
class Physics:
    """One family as the firmware evaluates it."""

    family: str
    params: tuple[str, ...]
    units: tuple[str, ...]
    columns: Columns | None = None  # (terms, qs, samples, temperature ref) -> (Z, W or None)
    correct: Callable | None = None  # (samples, t, p) -> corrected samples
    sensor: bool = False  # an error of a sensor: a correction the drivers can apply upstream

    @property
    def kind(self) -> str:
        return "correction" if self.correct is not None else "columns"


PHYSICS: dict[str, Physics] = {p.family: p for p in [
    Physics("coulomb_friction", ("lift_coulomb_N",), ("N",), lambda T, q, s, r: (_friction(T, q, s, r)[:, 0:1], None)),
    Physics("viscous_friction", ("lift_viscous_Ns_per_m",), ("N s/m",), lambda T, q, s, r: (_friction(T, q, s, r)[:, 3:4], None)),
    Physics("pressure_friction", ("lift_mu_a", "lift_mu_b"), ("1", "1"), lambda T, q, s, r: (_friction(T, q, s, r)[:, 1:3], None)),
    Physics("inertia", ("inertia_scale",), ("1",), _inertia),
    Physics("boom_cog_vs_extension", ("moving_mass_along_kg", "moving_mass_across_kg"), ("kg", "kg"), _boom_cog),
    Physics("payload_cog", ("payload_cog_dx_m", "payload_cog_dy_m"), ("m", "m"), _payload_cog),
    Physics("pressure_offset", ("lift_force_bias_N",), ("N",), _pressure_offset),
    Physics("pressure_gain", ("p1a_gain_error", "p1b_gain_error"), ("1", "1"), _pressure_gain, sensor=True),
    Physics("temperature", ("coulomb_N_per_degC", "viscous_law_Ns_per_m", "viscous_slope_Ns_per_m_per_degC"),
            ("N/degC", "N s/m", "N s/m/degC"), _temperature),
    Physics("angle_offset", ("theta1_offset_rad", "theta2_offset_rad"), ("rad", "rad"), correct=_angle_offset, sensor=True),
    Physics("angle_gain", ("theta1_gain_error", "theta2_gain_error"), ("1", "1"), correct=_angle_gain, sensor=True),
    Physics("ground_inclination", ("pitch_offset_rad",), ("rad",), correct=_ground, sensor=True),
    Physics("time_delay", ("pressure_lag_s",), ("s",), correct=_delay, sensor=True),
]}


@dataclass(frozen=True)
class Effect:
    """One part of the model beyond the declared columns: a family, or a discovered term."""

    family: str
    params: tuple[str, ...]
    term: Term | None = None  # a discovered term

    @property
    def name(self) -> str:
        return self.term.name if self.term is not None else self.family

    @property
    def physics(self) -> Physics | None:
        return PHYSICS.get(self.family)

    @property
    def kind(self) -> str:
        return "columns" if self.term is not None else self.physics.kind

    @property
    def k(self) -> int:
        return len(self.params)

    @property
    def scales_with_payload(self) -> bool:
        """Whether part of its torque is proportional to the payload (it then joins r)."""
        return self.term.payload if self.term is not None else self.family in PAYLOAD_FAMILIES


# families with a payload-proportional part (W != 0)
PAYLOAD_FAMILIES = ("inertia", "payload_cog")


def discovered_effect(term: Term, parameter: str) -> Effect:
    return Effect(DISCOVERED, (parameter,), term)


def effect_columns(effect: Effect, terms: PayloadRegressors, qs: QuasiStaticModel, s: MotionSamples,
                   temperature_ref_degC: float | None, payload_kg=None) -> tuple[np.ndarray, np.ndarray]:
    """(Z, W) of a column effect: N m and N m/kg per unit of each of its parameters."""
    if effect.term is not None:
        v = effect.term.values(terms, s, temperature_ref_degC)[:, None]
        return (np.zeros_like(v), v) if effect.term.payload else (v, np.zeros_like(v))
    Z, W = effect.physics.columns(terms, qs, s, temperature_ref_degC)
    return Z, (np.zeros_like(Z) if W is None else W)


def newey_west_scalar(r: np.ndarray, e: np.ndarray, lags: int) -> float:
    """Newey-West variance of the least-squares slope of y = m r + e (Bartlett weights)."""
    u = r * e
    s = float(u @ u)
    for lag in range(1, min(lags, len(u) - 1) + 1):
        s += 2.0 * (1.0 - lag / (lags + 1.0)) * float(u[lag:] @ u[:-lag])
    rr = float(r @ r)
    return max(s, 0.0) / (rr * rr) if rr > 0 else math.inf


class IdentifiedModel:
    """The declared payload model plus the effects identify added, for one loader + implement.

    values/cov: every parameter, declared first then each effect's, in ``names`` order (SI).
    temperature_ref_degC: the calibration's mean oil temperature (the temperature family's and
    the dictionary's reference; the declared model's viscosity prior uses its own, in qs).
    """

    def __init__(self, terms: PayloadRegressors, loader: str, implement: str, method: str, directions: list[int],
                 declared: list[str], effects: list[Effect], values: np.ndarray, cov: np.ndarray, *, viscous: bool = True,
                 inertia: bool = True, viscosity_ref_degC: float | None = None, temperature_ref_degC: float | None = None,
                 rms_residual_Nm: float = 1.0, n_windows: int = 0, declared_text: str | None = None,
                 apply_sensor_corrections: bool = True) -> None:
        self.terms = terms
        self.declared_text = declared_text or method
        self.loader, self.implement = loader, implement
        self.directions = sorted(int(d) for d in directions)
        # a payload calibration keeps a saturated chamber's transducer offset where its runs
        # determine it (quasi_static.calibrate, "p1b_offset_Pa"): the model has its column then
        floor = tuple(c for c in CHAMBERS if f"{c}_offset_Pa" in declared)
        self.qs = QuasiStaticModel(terms, method, viscous, inertia, viscosity_ref_degC, floor_offsets=floor)
        every = self.qs.column_names(self.directions)
        unknown = [n for n in declared if n not in every]
        if unknown:
            raise ValueError(f"the {method} model has no column {unknown[0]} (it has {', '.join(every)})")
        self._keep = [every.index(n) for n in declared]
        self.declared = list(declared)
        self.effects = list(effects)
        self.names = self.declared + [p for e in self.effects for p in e.params]
        self.values = np.asarray(values, dtype=float)
        self.cov = np.asarray(cov, dtype=float)
        if self.values.shape != (len(self.names),) or self.cov.shape != (len(self.names),) * 2:
            raise ValueError(f"{len(self.names)} parameters, {self.values.size} values and a {self.cov.shape} covariance")
        self.temperature_ref_degC = temperature_ref_degC
        self.rms_residual_Nm = float(rms_residual_Nm)
        self.n_windows = int(n_windows)
        self.apply_sensor_corrections = apply_sensor_corrections

    @classmethod
    def from_calibration(cls, terms: PayloadRegressors, loader: str, implement: str, cal: LiftCalibration,
                         temperature_ref_degC: float | None = None) -> "IdentifiedModel":
        """The payload tool's calibration of one method (felfw payload calibrate) as a model
        with nothing added: it weighs exactly as quasi_static.estimate does."""
        return cls(terms, loader, implement, cal.method, list(cal.directions), list(cal.names), [], cal.theta, cal.cov,
                   viscous=cal.viscous, inertia=cal.inertia, viscosity_ref_degC=cal.temperature_ref_degC,
                   temperature_ref_degC=temperature_ref_degC, rms_residual_Nm=cal.rms_residual_Nm, n_windows=cal.n_samples)

    @property
    def method(self) -> str:
        return self.qs.method

    @property
    def full_scale_kg(self) -> float:
        return self.terms.full_scale_kg

    def describe(self) -> str:
        """The model in --model notation, discovered terms in brackets."""
        return self.declared_text + "".join(f"+{DISCOVERED}[{e.name}]" if e.term is not None else f"+{e.family}" for e in self.effects)

    def _slices(self):
        j = len(self.declared)
        for e in self.effects:
            yield e, slice(j, j + e.k)
            j += e.k

    def parameter(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def corrections(self) -> list[tuple[Effect, np.ndarray]]:
        return [(e, self.values[sl]) for e, sl in self._slices() if e.kind == "correction"]

    def sensor_corrections(self) -> dict[str, float]:
        """Parameter -> value of every sensor error found (what drivers can correct upstream)."""
        return {n: float(v) for e, sl in self._slices() if e.physics is not None and e.physics.sensor
                for n, v in zip(e.params, self.values[sl])}

    def without_sensor_corrections(self) -> "IdentifiedModel":
        """The same model for signals the drivers have already corrected."""
        out = IdentifiedModel.__new__(IdentifiedModel)
        out.__dict__.update(self.__dict__)
        out.apply_sensor_corrections = False
        return out

    def _applies(self, e: Effect) -> bool:
        return self.apply_sensor_corrections or e.physics is None or not e.physics.sensor

    def corrected(self, s: MotionSamples, t: np.ndarray | None = None, values: np.ndarray | None = None) -> MotionSamples:
        """The signals corrected by the model's correction families, in the order found."""
        v = self.values if values is None else values
        for e, sl in self._slices():
            if e.kind == "correction" and self._applies(e):
                s = e.physics.correct(s, t, v[sl])
        return s

    def equation(self, s: MotionSamples, values: np.ndarray | None = None, saturated: dict | None = None,
                 clipped: bool = False):
        """(y, X, r) on corrected samples: y - X theta = m r + e with theta the linear
        parameters (the declared ones and those of the effects without a payload part); an
        effect that scales with the payload is applied at its values, its Z to y, its W to r.
        saturated: the chambers whose readings are saturated (online: the estimator's window test,
        quasi_static.window_saturation), else the declared model's own test on s. clipped: s
        are a run's consecutive readings (offline), read as quasi_static.estimate reads them
        (quasi_static.run_readings: clipped ones unclipped, saturated ones found)."""
        v = self.values if values is None else values
        if saturated is None and clipped:
            s, saturated = run_readings(s, self.terms.pressure_floor_Pa, self.terms.pressure_noise_Pa)
        y, X, r = self.qs.regression(s, self.directions, saturated)
        cols = [X[:, self._keep]]
        y, r = np.array(y, dtype=float), np.array(r, dtype=float)
        for e, sl in self._slices():
            if e.kind != "columns" or not self._applies(e):
                continue
            Z, W = effect_columns(e, self.terms, self.qs, s, self.temperature_ref_degC)
            if e.scales_with_payload:
                y, r = y - Z @ v[sl], r + W @ v[sl]
            else:
                cols.append(Z)
        return y, np.column_stack(cols), r

    def linear_index(self) -> list[int]:
        """Positions in names of the parameters that equation()'s X multiplies."""
        idx = list(range(len(self.declared)))
        for e, sl in self._slices():
            if e.kind == "columns" and self._applies(e) and not e.scales_with_payload:
                idx += list(range(sl.start, sl.stop))
        return idx

    # -- online: the interface OnlinePayloadEstimator uses ----------------------------------
    def regression(self, s: MotionSamples, directions=None, saturated: dict | None = None):
        """(y, X, r) of one sample or of arrays, corrections without a history applied;
        saturated as in equation()."""
        scalar = np.ndim(s.theta1) == 0
        if scalar:
            s = MotionSamples(*(np.atleast_1d(np.asarray(getattr(s, f), dtype=float)) for f in (
                "theta1", "theta2", "p1a", "p1b", "p2a", "p2b", "theta1_dot", "theta2_dot", "theta1_ddot", "theta2_ddot",
                "pitch", "roll", "temperature")), dt_s=s.dt_s)
        if any(e.family == "time_delay" and self._applies(e) for e, _ in self.corrections()):
            raise ValueError("the model corrects a channel delay: apply it upstream (without_sensor_corrections())")
        if scalar and saturated:
            saturated = {c: np.atleast_1d(v) for c, v in saturated.items()}
        y, X, r = self.equation(self.corrected(s), saturated=saturated)
        return (float(y[0]), X[0], float(r[0])) if scalar else (y, X, r)

    def regression_one(self, theta1, theta2, p1a, p1b, p2a, p2b, theta1_dot, theta2_dot, theta1_ddot, theta2_ddot,
                       pitch, roll, temperature, directions=None, saturated: dict | None = None):
        """regression() of one sample given as floats, X a list of floats: the online
        estimator's call (QuasiStaticModel.regression_one's signature)."""
        y, X, r = self.regression(MotionSamples(theta1, theta2, p1a, p1b, p2a, p2b, theta1_dot, theta2_dot, theta1_ddot,
                                                theta2_ddot, pitch, roll, temperature), directions, saturated)
        return y, X.tolist(), r

    @property
    def calibration(self) -> LiftCalibration:
        """The linear parameters as a LiftCalibration (the online estimator's parameter set)."""
        idx = self.linear_index()
        return LiftCalibration(self.method, [self.names[i] for i in idx], self.values[idx], self.cov[np.ix_(idx, idx)],
                               list(self.directions), self.rms_residual_Nm, self.n_windows, self.qs.viscous, self.qs.inertia,
                               self.qs.temperature_ref_degC, stribeck=self.qs.stribeck)

    # -- offline: one run's steady samples ------------------------------------------------------
    def _mass(self, s_full: MotionSamples, t, index, values):
        s = self.corrected(s_full, t, values).select(index)
        y, X, r = self.equation(s, values, clipped=True)
        lin = self.linear_index()
        e = y - X @ values[lin]
        rr = float(r @ r)
        return (float(r @ e) / rr if rr > 0 else math.nan), e, r, X

    def estimate(self, s_full: MotionSamples, t: np.ndarray, index: np.ndarray, direction: int) -> PayloadEstimate:
        """The payload (kg) from a run's samples s_full at times t, using the samples at index
        (its steady motion in one direction), with its standard deviation: the run's own
        scatter (Newey-West) and every parameter's uncertainty propagated (the linear ones
        analytically, the corrections and payload-proportional ones by central differences)."""
        if self.method != "paper-c" and direction not in self.directions:
            motion = "lifting" if direction > 0 else "lowering"
            raise DataError(f"the identified model was calibrated without {motion}: its friction does not apply to {motion}")
        m, e, r, X = self._mass(s_full, t, index, self.values)
        resid = e - m * r
        lags = max(1, int(round(HAC_WINDOW_S / s_full.dt_s)))
        var = newey_west_scalar(r, resid, lags)
        grad = np.zeros(len(self.names))
        lin = self.linear_index()
        rr = float(r @ r)
        grad[lin] = -(r @ X) / rr
        for i in sorted(set(range(len(self.names))) - set(lin)):
            h = max(1e-6, 1e-3 * abs(self.values[i]), 1e-2 * math.sqrt(max(self.cov[i, i], 0.0)))
            hi, lo = self.values.copy(), self.values.copy()
            hi[i] += h
            lo[i] -= h
            grad[i] = (self._mass(s_full, t, index, hi)[0] - self._mass(s_full, t, index, lo)[0]) / (2 * h)
        var += float(grad @ self.cov @ grad)
        return PayloadEstimate(m, math.sqrt(max(var, 0.0)), int(len(index)), direction, float(np.sqrt(np.mean(resid**2))))

    # -- the calibration file's content -------------------------------------------------------
    def as_dict(self) -> dict:
        sd = np.sqrt(np.clip(np.diag(self.cov), 0.0, None))
        units = {n: _declared_unit(n) for n in self.declared}
        for e in self.effects:
            us = e.physics.units if e.physics is not None else (e.term.unit,)
            units.update(zip(e.params, us))
        effects = []
        for e in self.effects:
            if e.term is not None:
                effects.append({"family": DISCOVERED, "name": e.term.name, "factors": list(e.term.factors),
                                "payload": bool(e.term.payload), "parameters": list(e.params)})
            else:
                effects.append({"family": e.family, "kind": e.kind, "parameters": list(e.params)})
        return {
            "format": FORMAT,
            "machine": {"loader": self.loader, "implement": self.implement, "full_scale_kg": self.full_scale_kg},
            "declared": {"model": self.declared_text, "method": self.method, "directions": list(self.directions), "viscous": bool(self.qs.viscous),
                         "inertia": bool(self.qs.inertia), "viscosity_ref_degC": self.qs.temperature_ref_degC,
                         "parameters": list(self.declared)},
            "effects": effects,
            "parameters": [{"name": n, "value": float(v), "std": float(s), "unit": units[n]}
                           for n, v, s in zip(self.names, self.values, sd)],
            "covariance": [[float(x) for x in row] for row in self.cov],
            "sensor_corrections": self.sensor_corrections(),
            "temperature_ref_degC": self.temperature_ref_degC,
            "rms_residual_Nm": self.rms_residual_Nm,
            "n_windows": self.n_windows,
        }

    @classmethod
    def from_dict(cls, doc, where: str, terms: PayloadRegressors, loader: str, implement: str) -> "IdentifiedModel":
        """The model a calibration file holds, for this machine (loader + implement): a file for
        another machine, an unknown family or a malformed key is refused with the file and key."""
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise DataError(f"{where}: format: expected {FORMAT} (a model from `felfw identify -o`)")
        key = "machine"
        try:
            mach = _mapping(doc, "machine", where)
            if (mach.get("loader"), mach.get("implement")) != (loader, implement):
                raise DataError(f"{where}: machine: identified for {mach.get('loader')} + {mach.get('implement')}, "
                                f"this machine is {loader} + {implement}")
            effects = []
            for i, e in enumerate(_list(doc, "effects", where)):
                key = f"effects[{i}]"
                if not isinstance(e, dict):
                    raise DataError(f"{where}: {key}: expected a mapping")
                fam = e.get("family")
                params = tuple(str(p) for p in e.get("parameters", ()))
                if fam == DISCOVERED:
                    key = f"effects[{i}].factors"
                    factors = tuple(str(f) for f in e.get("factors", ()))
                    bad = [f for f in factors if f not in BASE]
                    if bad or not factors:
                        raise DataError(f"{where}: {key}: unknown signal {bad[0] if bad else '(none)'!r} "
                                        f"(known: {', '.join(BASE)})")
                    if len(params) != 1:
                        raise DataError(f"{where}: effects[{i}].parameters: a discovered term has one parameter")
                    effects.append(discovered_effect(Term(factors, bool(e.get("payload", False))), params[0]))
                    continue
                if fam not in PHYSICS:
                    raise DataError(f"{where}: effects[{i}].family = {fam!r}: unknown family (known: "
                                    f"{', '.join([*PHYSICS, DISCOVERED])})")
                if params != PHYSICS[fam].params:
                    raise DataError(f"{where}: effects[{i}].parameters: {fam} has {', '.join(PHYSICS[fam].params)}")
                effects.append(Effect(fam, params))
            key = "declared"
            dec = _mapping(doc, "declared", where)
            key = "parameters"
            plist = _list(doc, "parameters", where)
            names = [str(p["name"]) for p in plist]
            values = np.array([float(p["value"]) for p in plist])
            key = "covariance"
            cov = np.array(doc["covariance"], dtype=float)
            key = "declared"
            ref = doc.get("temperature_ref_degC")
            vref = dec.get("viscosity_ref_degC")
            model = cls(terms, loader, implement, str(dec["method"]), [int(d) for d in dec["directions"]],
                        [str(n) for n in dec["parameters"]], effects, values, cov, viscous=bool(dec.get("viscous", True)),
                        inertia=bool(dec.get("inertia", True)), viscosity_ref_degC=None if vref is None else float(vref),
                        temperature_ref_degC=None if ref is None else float(ref),
                        rms_residual_Nm=float(doc.get("rms_residual_Nm", 1.0)), n_windows=int(doc.get("n_windows", 0)),
                        declared_text=str(dec.get("model") or dec["method"]))
        except DataError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise DataError(f"{where}: {key}: malformed ({exc})") from None
        if model.names != names:
            raise DataError(f"{where}: parameters: expected {', '.join(model.names)} in this order")
        if not np.all(np.isfinite(model.values)) or not np.all(np.isfinite(model.cov)):
            raise DataError(f"{where}: parameters: every value and covariance must be a finite number")
        return model


DECLARED_UNITS = (("_kgm", "kg m"), ("_Ns_per_m", "N s/m"), ("_N", "N"), ("_mu_a", "1"), ("_mu_b", "1"))


def _declared_unit(name: str) -> str:
    """The unit a declared parameter's name ends in (felfw.estimation.quasi_static's names)."""
    return next((u for suffix, u in DECLARED_UNITS if name.endswith(suffix)), "SI")


def _mapping(doc: dict, key: str, where: str) -> dict:
    v = doc.get(key)
    if not isinstance(v, dict):
        raise DataError(f"{where}: {key}: expected a mapping")
    return v


def _list(doc: dict, key: str, where: str) -> list:
    v = doc.get(key, [])
    if not isinstance(v, list):
        raise DataError(f"{where}: {key}: expected a list")
    return v
