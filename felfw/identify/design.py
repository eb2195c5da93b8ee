"""The regression of the declared model plus chosen library effects over a set of runs, and its
fit: corrections (angle zero, slope, delay) by Gauss-Newton, everything else linear.

With the calibration runs' known payloads m the model is

    y - m r = X theta + sum_c (Z_c + m W_c) beta_c + e                        (N m)

where y is the measured lift torque less the empty implement's gravity, X the declared
model's columns and r its payload regressor (felfw.identify.declared), and each chosen effect
c adds its columns (felfw.identify.library). A correction's columns are the sensitivity of the
residual to its parameters at the current fit, Z = -d(y - X theta)/dp, W = dr/dp, so one
least-squares step gives its increment; the signals are then corrected exactly and the step
repeated until the increments vanish.

Every row is one window of a constant-velocity region (felfw.identify.declared.windows): the
model is evaluated on the window's mean angles, speeds and pressures, the pressures as the
firmware reads them (felfw.identify.declared.RunPart._readings).

Column scaling and the tiny relative ridge are the payload calibration's (least_squares_hac),
so the declared model's own fit here is the payload tool's fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from felfw.estimation.quasi_static import (
    CALIBRATION_RIDGE,
    MotionSamples,
    least_squares_hac,
    unit_rms,
)
from felfw.identify.declared import STEP_S, WINDOW_S, DeclaredModel, RunPart
from felfw.identify.library import Candidate, Correction, TimeDelay

GAUSS_NEWTON_STEPS = 6
# a correction has converged when its increment is below this fraction of its sensitivity step
GN_TOLERANCE = 1e-3
ANGLE_STEP_RAD = 1e-3  # for the time-delay chain rule


Signals = tuple[MotionSamples, MotionSamples]  # (measured, instrumented) window samples of a run


def corrected(part: RunPart, corrections: dict[str, tuple[Correction, np.ndarray]], skip: str | None = None) -> MotionSamples:
    """The run's full-rate signals with every correction applied (in the order chosen) but the
    one keyed by skip."""
    full = part.full
    for key, (cand, p) in corrections.items():
        if key != skip:
            full = cand.correct(full, part.t, p)
    return full


def signals(part: RunPart, full: MotionSamples) -> Signals:
    """(measured, instrumented) window samples of a run's (corrected) signals."""
    ws = part.windowed(full)
    return ws, part.instrumented(ws)


@dataclass
class Block:
    """The stacked regression over runs: one row per window."""

    y: np.ndarray  # N m
    X: np.ndarray  # declared columns
    r: np.ndarray  # N m/kg
    m: np.ndarray  # known payload of each row (NaN in test runs), kg
    run: np.ndarray  # index into the parts list
    cols: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # candidate key -> (Z, W)

    @property
    def target(self) -> np.ndarray:
        """y - m r: what the model must explain when the payload is known."""
        return self.y - self.m * self.r

    def effect(self, key: str) -> np.ndarray:
        Z, W = self.cols[key]
        return Z + self.m[:, None] * W


def _evaluate(model: DeclaredModel, inst: MotionSamples, theta: np.ndarray, saturated: dict) -> tuple[np.ndarray, np.ndarray]:
    """(y - X theta, r) with every pressure instrumented: a sensitivity is a regressor, and the
    measured pressures' noise must stay out of it."""
    y, X, r = model.regression(inst, inst, saturated)
    return y - X @ theta, r


def _sensitivity(model: DeclaredModel, cand: Correction, part: RunPart, full: MotionSamples, theta: np.ndarray, p: np.ndarray):
    """(Z, W) of a correction at parameters p: Z = -d(y - X theta)/dp, W = dr/dp (central differences)."""
    if isinstance(cand, TimeDelay):
        return _delay_sensitivity(model, signals(part, cand.correct(full, part.t, p))[1], theta, part.saturated)
    Z = np.empty((len(part), cand.k))
    W = np.empty((len(part), cand.k))
    for i, h in enumerate(cand.steps):
        dp = np.zeros(cand.k)
        dp[i] = h
        q_hi, r_hi = _evaluate(model, signals(part, cand.correct(full, part.t, p + dp))[1], theta, part.saturated)
        q_lo, r_lo = _evaluate(model, signals(part, cand.correct(full, part.t, p - dp))[1], theta, part.saturated)
        Z[:, i] = -(q_hi - q_lo) / (2 * h)
        W[:, i] = (r_hi - r_lo) / (2 * h)
    return Z, W


def _delay_sensitivity(model: DeclaredModel, inst: MotionSamples, theta: np.ndarray, saturated: dict):
    """d/dtau of theta(t - tau) is -dtheta/dt: the chain rule on the angle sensitivities keeps
    the sensor noise out of the column (a finite difference in time would difference it)."""
    q_sum = np.zeros(len(inst))
    r_sum = np.zeros(len(inst))
    h = ANGLE_STEP_RAD
    for name, rate in (("theta1", inst.theta1_dot), ("theta2", inst.theta2_dot)):
        q_hi, r_hi = _evaluate(model, replace(inst, **{name: getattr(inst, name) + h}), theta, saturated)
        q_lo, r_lo = _evaluate(model, replace(inst, **{name: getattr(inst, name) - h}), theta, saturated)
        q_sum += -rate * (q_hi - q_lo) / (2 * h)
        r_sum += -rate * (r_hi - r_lo) / (2 * h)
    return -q_sum[:, None], r_sum[:, None]


def columns(model: DeclaredModel, part: RunPart, full: MotionSamples, inst: MotionSamples, cand: Candidate,
            corrections: dict[str, tuple[Correction, np.ndarray]], theta: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(Z, W) of one candidate on one run at the current corrections."""
    if isinstance(cand, Correction):
        own = corrections.get(cand.key, (cand, np.zeros(cand.k)))[1]
        base = full if cand.key not in corrections else corrected(part, corrections, skip=cand.key)
        return _sensitivity(model, cand, part, base, theta, own)
    Z, W = cand.columns(model, inst, part)
    return Z, (np.zeros_like(Z) if W is None else W)


def build(model: DeclaredModel, parts: list[RunPart], corrections: dict[str, tuple[Correction, np.ndarray]],
          candidates: list[Candidate], theta: np.ndarray | None) -> Block:
    """The stacked regression of parts at the given corrections, one row per window, with the
    columns of every candidate (a correction's sensitivity needs the declared parameters theta)."""
    ys, Xs, rs, ms, runs = [], [], [], [], []
    cols: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {c.key: [] for c in candidates}
    state = (id(model), tuple((k, p.tobytes()) for k, (_, p) in corrections.items()))
    at = None if theta is None else np.asarray(theta, dtype=float).tobytes()
    for i, part in enumerate(parts):
        rows = part.memo.get(state)
        if rows is None:  # a run's rows depend only on the model and the corrections applied to it
            full = corrected(part, corrections)
            ws, inst = signals(part, full)
            rows = part.memo[state] = (full, inst, model.regression(ws, inst, part.saturated))
        full, inst, (y, X, r) = rows
        ys.append(y), Xs.append(X), rs.append(r)
        ms.append(np.full(len(part), np.nan if part.payload_kg is None else part.payload_kg))
        runs.append(np.full(len(part), i))
        for c in candidates:
            # a correction's sensitivity also depends on the declared parameters theta; a held
            # family shares its family's key but not its columns
            key = (state, c.key, type(c).__name__, getattr(c, "keep", None), at if isinstance(c, Correction) else None)
            got = part.memo.get(key)
            if got is None:
                got = part.memo[key] = columns(model, part, full, inst, c, corrections, theta)
            cols[c.key].append(got)
    return Block(np.concatenate(ys), np.concatenate(Xs), np.concatenate(rs), np.concatenate(ms), np.concatenate(runs),
                 {f: (np.concatenate([z for z, _ in v]), np.concatenate([w for _, w in v])) for f, v in cols.items()})


def scaled_lstsq(A: np.ndarray, y: np.ndarray, ridge: float = CALIBRATION_RIDGE) -> np.ndarray:
    """Least squares on unit-RMS columns with the payload calibration's relative ridge."""
    As, scale = unit_rms(A)
    n, k = As.shape
    beta = np.linalg.solve(As.T @ As + ridge * n * np.eye(k), As.T @ y)
    return beta / scale


def hac_lags() -> int:
    """Newey-West lags over the window averages: overlapping windows share samples, and
    pressure and friction transients correlate neighbouring windows a little further."""
    return int(math.ceil(WINDOW_S / STEP_S)) + 2


@dataclass
class Fit:
    """The declared model plus chosen effects, fitted to calibration runs."""

    effects: list[Candidate]
    theta: np.ndarray  # declared parameters
    beta: dict[str, np.ndarray]  # candidate key -> parameters (a correction's: its final value)
    corrections: dict[str, tuple[Correction, np.ndarray]]
    names: list[str]  # every parameter, declared first
    values: np.ndarray
    cov: np.ndarray
    block: Block  # the regression at the converged corrections (no candidate columns but the effects')
    residual: np.ndarray  # N m, per used calibration sample
    iterations: int = 0

    @property
    def rms_Nm(self) -> float:
        return float(np.sqrt(np.mean(self.residual**2)))

    def design(self) -> np.ndarray:
        """The regression matrix at the converged corrections: declared columns and effects'."""
        return np.column_stack([self.block.X] + [self.block.effect(c.key) for c in self.effects])

    def parameters(self) -> list[dict]:
        sd = np.sqrt(np.clip(np.diag(self.cov), 0.0, None))
        return [{"name": n, "value": float(v), "std": float(s)} for n, v, s in zip(self.names, self.values, sd)]


def fit(model: DeclaredModel, parts: list[RunPart], effects: list[Candidate], lags: int) -> Fit:
    """Fit the declared model and the given effects to calibration runs (known payloads)."""
    corrections: dict[str, tuple[Correction, np.ndarray]] = {c.key: (c, np.zeros(c.k)) for c in effects if isinstance(c, Correction)}
    theta = None
    q = None
    it = 0
    for it in range(1, GAUSS_NEWTON_STEPS + 1):
        if theta is None:
            blk0 = build(model, parts, corrections, [], None)
            theta = scaled_lstsq(blk0.X, blk0.target)
        blk = build(model, parts, corrections, effects, theta)
        A = np.column_stack([blk.X] + [blk.effect(c.key) for c in effects])
        sol = scaled_lstsq(A, blk.target)
        q = blk.X.shape[1]
        theta = sol[:q]
        done = True
        j = q
        for c in effects:
            if isinstance(c, Correction):
                step = sol[j:j + c.k]
                corrections[c.key] = (c, corrections[c.key][1] + step)
                ref = np.array([h if h > 0 else 1e-3 for h in c.steps])
                done &= bool(np.all(np.abs(step) < GN_TOLERANCE * ref))
            j += c.k
        if done:
            break
    # the final point: corrections applied, one linear fit with its HAC covariance
    blk = build(model, parts, corrections, effects, theta)
    A = np.column_stack([blk.X] + [blk.effect(c.key) for c in effects])
    sol, cov, resid = least_squares_hac(blk.target, A, lags, CALIBRATION_RIDGE)
    q = blk.X.shape[1]
    names = list(model.names)
    values = list(sol[:q])
    beta = {}
    j = q
    for c in effects:
        names += list(c.params)
        if isinstance(c, Correction):
            val = corrections[c.key][1] + sol[j:j + c.k]  # the last (vanishing) increment included
            corrections[c.key] = (c, val)
        else:
            val = sol[j:j + c.k]
        beta[c.key] = val
        values += list(val)
        j += c.k
    return Fit(list(effects), sol[:q], beta, corrections, names, np.array(values), cov, blk, resid, it)

