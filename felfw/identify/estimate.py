"""The payload of one run from a fitted model (declared, or declared plus effects).

With the model's parameters fixed, a run's windows give y - X theta - sum Z beta =
m (r + sum W beta): the payload m by least squares (eq. 5.1 solved for m, as the payload
tool does), its standard deviation from the run's own scatter (Newey-West) and the fit's
parameter covariance, propagated. A test run's truth is never seen here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from felfw.estimation.quasi_static import least_squares_hac
from felfw.identify.declared import DeclaredModel, RunPart
from felfw.identify.design import Fit, corrected, signals
from felfw.identify.library import ColumnEffect, Correction

GRADIENT_STEP = 1e-3  # of a correction's sensitivity step, for dm/dp


@dataclass(frozen=True)
class RunEstimate:
    mass_kg: float
    std_kg: float
    direction: int
    windows: int


def _direction(part: RunPart) -> int:
    """Lifting if the run lifts steadily, else lowering (the payload tool's 'auto')."""
    return 1 if np.any(part.direction > 0) else -1


def _equation(model: DeclaredModel, part: RunPart, f: Fit, corrections, direction: int):
    """(y', r', X, columns) over the run's windows in one direction, with the fit's columns."""
    keep = part.window_direction == direction
    full = corrected(part, corrections)
    ws, inst = signals(part, full)
    y, X, r = model.regression(ws, inst)
    yp = y - X @ f.theta
    rp = r.copy()
    cols = []
    for c in f.effects:
        if isinstance(c, ColumnEffect):
            Z, W = c.columns(model, inst, part)
            W = np.zeros_like(Z) if W is None else W
            yp = yp - Z @ f.beta[c.family]
            rp = rp + W @ f.beta[c.family]
            cols.append(Z[keep])
    return yp[keep], rp[keep], X[keep], cols


def estimate_run(model: DeclaredModel, part: RunPart, f: Fit, lags: int) -> RunEstimate:
    direction = _direction(part)
    yp, rp, X, cols = _equation(model, part, f, f.corrections, direction)
    if yp.size < 2:
        return RunEstimate(float("nan"), float("nan"), direction, int(yp.size))
    (m,), cov, _ = least_squares_hac(yp, rp[:, None], lags)
    # dm/d(parameter): linear parameters analytically, corrections by central differences
    denom = float(rp @ rp)
    grad = [-(rp @ X) / denom]
    grad += [-(rp @ Z) / denom for Z in cols]
    g = np.concatenate(grad) if grad else np.zeros(0)
    order = list(model.names) + [p for c in f.effects if isinstance(c, ColumnEffect) for p in c.params]
    full = np.zeros(len(f.names))
    for name, val in zip(order, g):
        full[f.names.index(name)] = val
    for c in f.effects:
        if not isinstance(c, Correction):
            continue
        base = f.corrections[c.family][1]
        for i, h0 in enumerate(c.steps or (1e-3,)):
            h = (h0 if h0 > 0 else 1e-3) * 10 * GRADIENT_STEP
            d = np.zeros(c.k)
            d[i] = h
            ms = []
            for sgn in (1, -1):
                corr = dict(f.corrections)
                corr[c.family] = (c, base + sgn * d)
                y2, r2, _, _ = _equation(model, part, f, corr, direction)
                ms.append(float(r2 @ y2) / float(r2 @ r2))
            full[f.names.index(c.params[i])] = (ms[0] - ms[1]) / (2 * h)
    var = float(cov[0, 0]) + float(full @ f.cov @ full)
    return RunEstimate(float(m), math.sqrt(max(var, 0.0)), direction, int(yp.size))
