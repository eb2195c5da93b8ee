"""Beyond the fixed library: a term discovered from a generic dictionary of physically
plausible functions of the measured signals (felfw.estimation.identified_terms), when the
residual stays above the noise floor after the library.

1. Every dictionary term becomes a column (the windows' signals, pressures instrumented as
   for every column); the current model's design D is projected out of the columns and of the
   target, collinear duplicates are dropped (|correlation| > DUPLICATE_CORRELATION).
2. An L1 path (lasso on unit-RMS columns, by FISTA, warm-started from the largest penalty
   down) orders the terms by when they enter; cross-validation grouped by run (each
   calibration run held out in turn) says whether any point of the path beats the empty model
   on held-out runs (one-standard-error rule). If none does, nothing is proposed.
3. The first terms to enter are proposed, and each goes through the library's own tests
   (felfw.identify.selection.Selector): the HAC F-test at ALPHA over the dictionary's size
   (Bonferroni), grouped cross-validation, the placebo's bar, the held-out runs' weighing (a
   term without physics must not weigh worse: selection.weighing_cv), and a bound: adding the
   term changes the fitted torque by at most DISCOVERED_SHARE of the full-scale payload's
   torque (a larger change is a modelling error, not an effect).

A kept term is a first-class part of the augmented model: its coefficient, standard deviation
and formula go to the model file, and the firmware evaluates it.
"""

from __future__ import annotations

import math

import numpy as np

from felfw.estimation.identified import DISCOVERED, discovered_effect
from felfw.estimation.identified_terms import Term, dictionary
from felfw.identify.declared import DeclaredModel, RunPart, has_column
from felfw.identify.design import Fit, build
from felfw.identify.floor import SIGNALS
from felfw.identify.library import ANGLE, Bound, ColumnEffect, Limits, Signal
from felfw.identify.selection import ALPHA, _scale

DUPLICATE_CORRELATION = 0.995
PATH_POINTS = 16  # penalties from the largest (empty model) down to PATH_RATIO of it
PATH_RATIO = 1e-2
FISTA_ITERATIONS = 200
MAX_PROPOSALS = 4
MAX_DISCOVERED = 2  # terms kept at most: more is a model to write, not a term to find
DISCOVERED_SHARE = 0.10  # of the full-scale payload's torque: the most a discovered term may change the fitted torque


class DiscoveredTerm(ColumnEffect):
    """A dictionary term as a candidate (its parameter is the term's coefficient)."""

    family = DISCOVERED
    physics = "a term of the generic dictionary: no family of the library describes it"

    def __init__(self, term: Term) -> None:
        self.term = term
        self.name = term.name
        self.limit_Nm = math.inf  # the bound on its net torque (set by propose)

    @property
    def key(self) -> str:
        return f"{DISCOVERED}:{self.name}"

    @property
    def params(self):
        return (f"c[{self.name}]",)

    @property
    def units(self):
        return (self.term.unit,)

    @property
    def kind(self):
        return "columns"

    @property
    def effect(self):
        return discovered_effect(self.term, self.params[0])

    @property
    def signal(self) -> Signal:  # the first factor that is a diagnosed signal
        for f in self.term.factors:
            if f in SIGNALS:
                unit, k = SIGNALS[f]
                return Signal(f, unit, k)
        return ANGLE

    def columns(self, model, s, part):
        v = self.term.values(model.terms, s, model.temperature_ref_degC)[:, None]
        return (np.zeros_like(v), v) if self.term.payload else (v, None)

    def bounds(self, model, limits):
        return []  # a dictionary coefficient has no physical range of its own: its torque has (violations)

    def violations(self, current: Fit, trial: Fit) -> list[dict]:
        """The term's bound: the torque the augmented model fits differs from the current
        model's by at most DISCOVERED_SHARE of the full-scale payload's torque, at every
        calibration window (a term collinear with the model is judged by its net effect, not
        by its own, possibly large, coefficient)."""
        change = float(np.max(np.abs(current.residual - trial.residual)))
        if change <= self.limit_Nm:
            return []
        return [{"parameter": f"torque change of {self.name}", "value": float(f"{change:.4g}"), "std": 0.0,
                 "bound": [-float(f"{self.limit_Nm:.4g}"), float(f"{self.limit_Nm:.4g}")],
                 "by": float(f"{change - self.limit_Nm:.4g}"), "by_std": None,
                 "why": f"a discovered term changes the fitted torque by at most {100 * DISCOVERED_SHARE:g} % of the "
                        f"full-scale payload's torque"}]


def _dedupe(C: np.ndarray) -> list[int]:
    """Columns kept: in dictionary order (simpler terms first), none nearly collinear with an earlier one."""
    corr = np.abs(C.T @ C) / len(C)
    kept: list[int] = []
    for j in range(C.shape[1]):
        if not kept or corr[j, kept].max() < DUPLICATE_CORRELATION:
            kept.append(j)
    return kept


def lasso_path(A: np.ndarray, y: np.ndarray, penalties: np.ndarray, gram_max: float | None = None) -> np.ndarray:
    """Coefficients (len(penalties) x k) of min (1/2n)|y - A b|^2 + lam |b|_1 along the path
    (FISTA, each penalty warm-started from the previous one). gram_max: an upper bound of the
    largest eigenvalue of A'A (FISTA's step needs a bound, not the value; the rows of a fold are
    a subset of the rows of all runs, whose Gram bounds the fold's)."""
    n, k = A.shape
    AtA = A.T @ A / n
    L = (float(np.linalg.eigvalsh(AtA)[-1]) if gram_max is None else gram_max / n) or 1.0
    G = AtA / L
    h = A.T @ y / (n * L)
    b = np.zeros(k)
    out = np.zeros((len(penalties), k))
    for i, lam in enumerate(penalties):
        z, t, thr = b.copy(), 1.0, lam / L
        for _ in range(FISTA_ITERATIONS):
            w = z - (G @ z - h)
            b_new = np.sign(w) * np.maximum(np.abs(w) - thr, 0.0)
            step = b_new - b
            t_new = 0.5 * (1.0 + math.sqrt(1.0 + 4.0 * t * t))
            z = b_new + ((t - 1.0) / t_new) * step
            b, t = b_new, t_new
            if np.abs(step).max() < 1e-6 * thr:
                break
        out[i] = b
    return out


def propose(model: DeclaredModel, calibration: list[RunPart], current: Fit, full_scale_kg: float) -> tuple[list[DiscoveredTerm], dict]:
    """The dictionary terms the L1 path proposes against the current fit, in the order they
    enter, and what the path showed (for the JSON)."""
    terms = dictionary(has_column(calibration, "temperature") and model.temperature_ref_degC is not None)
    held = {e.key for e in current.effects}
    cands = [c for c in (DiscoveredTerm(t) for t in terms) if c.key not in held]
    blk = build(model, calibration, current.corrections, current.effects + cands, current.theta)
    D = np.column_stack([blk.X] + [blk.effect(e.key) for e in current.effects])
    Q, _ = np.linalg.qr(_scale(D))
    y = blk.target
    e = y - Q @ (Q.T @ y)
    C = np.column_stack([blk.effect(c.key) for c in cands])
    Cp = C - Q @ (Q.T @ C)
    raw = np.sqrt(np.mean(C * C, axis=0))
    rms = np.sqrt(np.mean(Cp * Cp, axis=0))
    alive = np.flatnonzero((rms > 1e-6 * np.where(raw > 0, raw, 1.0)) & np.isfinite(rms))
    As = Cp[:, alive] / rms[alive]
    keep = alive[_dedupe(As)]
    As = Cp[:, keep] / rms[keep]
    info = {"dictionary": len(cands), "distinct": int(len(keep)), "alpha": ALPHA / len(cands)}
    if not len(keep):
        return [], {**info, "proposed": [], "reason": "every dictionary term is inside the model already"}
    n = len(e)
    lam_max = float(np.max(np.abs(As.T @ e)) / n)
    penalties = lam_max * np.logspace(0.0, math.log10(PATH_RATIO), PATH_POINTS)
    # grouped cross-validation of the path: each calibration run held out in turn
    runs = np.unique(blk.run)
    sse = np.zeros((len(runs), len(penalties)))
    gram_max = float(np.linalg.eigvalsh(As.T @ As)[-1])  # bounds every fold's: A_f'A_f <= A'A
    for i, g in enumerate(runs):
        test = blk.run == g
        path = lasso_path(As[~test], e[~test], penalties, gram_max)
        sse[i] = np.sum((e[test][:, None] - As[test] @ path.T) ** 2, axis=0)
    cv = sse.sum(axis=0)
    best = int(np.argmin(cv))
    se = float(np.std(sse[:, best] - sse[:, 0], ddof=1) * math.sqrt(len(runs))) if len(runs) > 1 else 0.0
    chosen = min(i for i in range(len(penalties)) if cv[i] <= cv[best] + se)  # one-SE rule: the sparsest as good
    info["held_out_reduction"] = round(1.0 - float(cv[best]) / float(cv[0]), 4) if cv[0] > 0 else 0.0
    if chosen == 0 or cv[best] >= cv[0]:
        return [], {**info, "proposed": [], "reason": "no point of the L1 path lowers the held-out error (grouped by run)"}
    path = lasso_path(As, e, penalties[: max(chosen, 1) + 1])
    order: list[int] = []
    for row in path:
        for j in np.flatnonzero(row):
            if j not in order:
                order.append(int(j))
    proposed = [cands[keep[j]] for j in order[:MAX_PROPOSALS]]
    limit = DISCOVERED_SHARE * full_scale_kg * float(np.max(np.abs(blk.r)))
    for c in proposed:
        c.limit_Nm = limit
    info["proposed"] = [c.name for c in proposed]
    return proposed, info
