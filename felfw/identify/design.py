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

Column scaling and the tiny relative ridge are the payload calibration's (least_squares_hac),
so the declared model's own fit here is the payload tool's fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from felfw.estimation.quasi_static import CALIBRATION_RIDGE, MotionSamples, least_squares_hac
from felfw.identify.declared import DeclaredModel, RunPart
from felfw.identify.library import Candidate, Correction, TimeDelay

# The quasi-static model explains the slow part of the torque: averaging over a second keeps the
# pressure transducers' white noise and the boom's hydraulic oscillation (a few Hz on its oil
# springs) out of both sides of the regression. Averaging y and every column over the same
# windows keeps y = A beta exact (the model is linear in its parameters), and it keeps a
# column built from a measured pressure from "explaining" that pressure's own noise in y.
WINDOW_S = 1.0
STEP_S = 0.5
GAUSS_NEWTON_STEPS = 6
# a correction has converged when its increment is below this fraction of its sensitivity step
GN_TOLERANCE = 1e-3
ANGLE_STEP_RAD = 1e-3  # for the time-delay chain rule


Signals = tuple[MotionSamples, MotionSamples]  # (measured, instrumented) signals of a run


def corrected(part: RunPart, corrections: dict[str, tuple[Correction, np.ndarray]], skip: str | None = None) -> Signals:
    """The run's full signals, measured and instrumented, with every correction applied (in the
    order chosen) but the one named by skip."""
    full, inst = part.full, part.inst
    for fam, (cand, p) in corrections.items():
        if fam != skip:
            full, inst = cand.correct(full, part.t, p), cand.correct(inst, part.t, p)
    return full, inst


def _select(sig: Signals, index: np.ndarray) -> Signals:
    return sig[0].select(index), sig[1].select(index)


def _correct(cand: Correction, sig: Signals, t: np.ndarray, p: np.ndarray) -> Signals:
    return cand.correct(sig[0], t, p), cand.correct(sig[1], t, p)


@dataclass
class Block:
    """The stacked regression over runs: one row per averaging window."""

    y: np.ndarray  # N m
    X: np.ndarray  # declared columns
    r: np.ndarray  # N m/kg
    m: np.ndarray  # known payload of each row (NaN in test runs), kg
    run: np.ndarray  # index into the parts list
    cols: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # family -> (Z, W)

    @property
    def target(self) -> np.ndarray:
        """y - m r: what the model must explain when the payload is known."""
        return self.y - self.m * self.r

    def effect(self, family: str) -> np.ndarray:
        Z, W = self.cols[family]
        return Z + self.m[:, None] * W


def _evaluate(model: DeclaredModel, sig: Signals, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(y - X theta, r) of the (selected) samples, all from the instrumented pressures: a
    sensitivity is a regressor, and the measured pressures' noise must stay out of it."""
    inst = sig[1]
    y, X, r = model.regression(inst, inst)
    return y - X @ theta, r


def _sensitivity(model: DeclaredModel, cand: Correction, part: RunPart, sig: Signals, theta: np.ndarray, p: np.ndarray):
    """(Z, W) of a correction at parameters p: Z = -d(y - X theta)/dp, W = dr/dp (central differences)."""
    if isinstance(cand, TimeDelay):
        return _delay_sensitivity(model, part, _select(_correct(cand, sig, part.t, p), part.index), theta)
    n = len(part)
    Z = np.empty((n, cand.k))
    W = np.empty((n, cand.k))
    for i, h in enumerate(cand.steps):
        dp = np.zeros(cand.k)
        dp[i] = h
        q_hi, r_hi = _evaluate(model, _select(_correct(cand, sig, part.t, p + dp), part.index), theta)
        q_lo, r_lo = _evaluate(model, _select(_correct(cand, sig, part.t, p - dp), part.index), theta)
        Z[:, i] = -(q_hi - q_lo) / (2 * h)
        W[:, i] = (r_hi - r_lo) / (2 * h)
    return Z, W


def _delay_sensitivity(model: DeclaredModel, part: RunPart, sig: Signals, theta: np.ndarray):
    """d/dtau of theta(t - tau) is -dtheta/dt: the chain rule on the angle sensitivities keeps
    the sensor noise out of the column (a finite difference in time would difference it)."""
    s, inst = sig
    q_sum = np.zeros(len(part))
    r_sum = np.zeros(len(part))
    h = ANGLE_STEP_RAD
    for name, rate in (("theta1", s.theta1_dot), ("theta2", s.theta2_dot)):
        def moved(d, name=name):
            return replace(s, **{name: getattr(s, name) + d}), replace(inst, **{name: getattr(inst, name) + d})

        q_hi, r_hi = _evaluate(model, moved(h), theta)
        q_lo, r_lo = _evaluate(model, moved(-h), theta)
        q_sum += -rate * (q_hi - q_lo) / (2 * h)
        r_sum += -rate * (r_hi - r_lo) / (2 * h)
    return -q_sum[:, None], r_sum[:, None]


def windows(part: RunPart, window_s: float = WINDOW_S, step_s: float = STEP_S) -> tuple[np.ndarray, np.ndarray]:
    """(start, stop) positions, into the run's used samples, of the averaging windows: inside
    each constant-velocity region (never across a gap or a change of direction), window_s
    long every step_s; a region shorter than a window is one window."""
    dt = float(np.median(np.diff(part.t)))
    w = max(1, int(round(window_s / dt)))
    st = max(1, int(round(step_s / dt)))
    breaks = np.flatnonzero((np.diff(part.index) != 1) | (np.diff(part.direction) != 0)) + 1
    edges = np.concatenate([[0], breaks, [len(part)]])
    starts, stops = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        if b - a <= w:
            starts.append(a), stops.append(b)
            continue
        s0 = np.arange(a, b - w + 1, st)
        starts.extend(s0), stops.extend(s0 + w)
    return np.asarray(starts, dtype=int), np.asarray(stops, dtype=int)


def window_means(x: np.ndarray, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """Mean of x (rows) over each [start, stop) window."""
    x2 = x if x.ndim > 1 else x[:, None]
    c = np.vstack([np.zeros((1, x2.shape[1])), np.cumsum(x2, axis=0)])
    out = (c[stops] - c[starts]) / (stops - starts)[:, None]
    return out if x.ndim > 1 else out[:, 0]


def build(model: DeclaredModel, parts: list[RunPart], corrections: dict[str, tuple[Correction, np.ndarray]],
          candidates: list[Candidate], theta: np.ndarray | None, averaged: bool = True) -> Block:
    """The stacked regression of parts at the given corrections, averaged over windows() (or
    one row per sample), with the columns of every candidate (a correction's sensitivity needs
    the declared parameters theta)."""
    ys, Xs, rs, ms, runs = [], [], [], [], []
    cols: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {c.family: [] for c in candidates}
    for i, part in enumerate(parts):
        sig = corrected(part, corrections)
        s, inst = _select(sig, part.index)
        y, X, r = model.regression(s, inst)
        a, b = windows(part) if averaged else (np.arange(len(part)), np.arange(len(part)) + 1)
        ys.append(window_means(y, a, b)), Xs.append(window_means(X, a, b)), rs.append(window_means(r, a, b))
        ms.append(np.full(len(a), np.nan if part.payload_kg is None else part.payload_kg))
        runs.append(np.full(len(a), i))
        for c in candidates:
            if isinstance(c, Correction):
                own = corrections.get(c.family, (c, np.zeros(c.k)))[1]
                base = sig if c.family not in corrections else corrected(part, corrections, skip=c.family)
                Z, W = _sensitivity(model, c, part, base, theta, own)
            else:
                Z, W = c.columns(model, inst, part)
                W = np.zeros_like(Z) if W is None else W
            cols[c.family].append((window_means(Z, a, b), window_means(W, a, b)))
    return Block(np.concatenate(ys), np.concatenate(Xs), np.concatenate(rs), np.concatenate(ms), np.concatenate(runs),
                 {f: (np.concatenate([z for z, _ in v]), np.concatenate([w for _, w in v])) for f, v in cols.items()})


def scaled_lstsq(A: np.ndarray, y: np.ndarray, ridge: float = CALIBRATION_RIDGE) -> np.ndarray:
    """Least squares on unit-RMS columns with the payload calibration's relative ridge."""
    scale = np.sqrt(np.mean(A * A, axis=0))
    scale[scale == 0] = 1.0
    As = A / scale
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
    beta: dict[str, np.ndarray]  # family -> parameters (a correction's: its final value)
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
        """[X, effect columns] at the fit (a correction's columns are its sensitivities here)."""
        return np.column_stack([self.block.X] + [self.block.effect(c.family) for c in self.effects])

    def parameters(self) -> list[dict]:
        sd = np.sqrt(np.clip(np.diag(self.cov), 0.0, None))
        return [{"name": n, "value": float(v), "std": float(s)} for n, v, s in zip(self.names, self.values, sd)]


def fit(model: DeclaredModel, parts: list[RunPart], effects: list[Candidate], lags: int) -> Fit:
    """Fit the declared model and the given effects to calibration runs (known payloads)."""
    corrections: dict[str, tuple[Correction, np.ndarray]] = {c.family: (c, np.zeros(c.k)) for c in effects if isinstance(c, Correction)}
    theta = None
    q = None
    it = 0
    for it in range(1, GAUSS_NEWTON_STEPS + 1):
        if theta is None:
            blk0 = build(model, parts, corrections, [], None)
            theta = scaled_lstsq(blk0.X, blk0.target)
        blk = build(model, parts, corrections, effects, theta)
        A = np.column_stack([blk.X] + [blk.effect(c.family) for c in effects])
        sol = scaled_lstsq(A, blk.target)
        q = blk.X.shape[1]
        theta = sol[:q]
        done = True
        j = q
        for c in effects:
            if isinstance(c, Correction):
                step = sol[j:j + c.k]
                corrections[c.family] = (c, corrections[c.family][1] + step)
                ref = np.array([h if h > 0 else 1e-3 for h in c.steps])
                done &= bool(np.all(np.abs(step) < GN_TOLERANCE * ref))
            j += c.k
        if done:
            break
    # the final point: corrections applied, one linear fit with its HAC covariance
    blk = build(model, parts, corrections, effects, theta)
    A = np.column_stack([blk.X] + [blk.effect(c.family) for c in effects])
    sol, cov, resid = least_squares_hac(blk.target, A, lags, CALIBRATION_RIDGE)
    q = blk.X.shape[1]
    names = list(model.names)
    values = list(sol[:q])
    beta = {}
    j = q
    for c in effects:
        names += list(c.params)
        if isinstance(c, Correction):
            val = corrections[c.family][1] + sol[j:j + c.k]  # the last (vanishing) increment included
            corrections[c.family] = (c, val)
        else:
            val = sol[j:j + c.k]
        beta[c.family] = val
        values += list(val)
        j += c.k
    return Fit(list(effects), sol[:q], beta, corrections, names, np.array(values), cov, blk, resid, it)


def rms(x: np.ndarray) -> float:
    return float(math.sqrt(np.mean(np.square(x)))) if np.size(x) else float("nan")
