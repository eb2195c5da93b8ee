"""What a fit leaves: residual diagnostics, grouped by run.

All on the fit's window residuals (felfw.identify.design.windows: one-second means every half
second inside each constant-velocity region):

- whiteness: the Ljung-Box test (statsmodels) on each run's residual decimated to
  non-overlapping windows, so that the test sees the model's misfit, not the windows' overlap;
- cross-correlation with every measured and derived signal (felfw.identify.floor.SIGNALS:
  angles, the tool's world angle, stroke, speeds, acceleration, the four pressures, the lift
  flow, oil temperature, pitch, the payload) at lags up to LAG_S, within runs;
- conditional means: the mean residual by direction (lifting / lowering), and per direction by
  bin of each of those signals, with standard errors from the run-to-run scatter where a bin
  spans several runs (felfw.identify.floor.follows tests them).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from statsmodels.stats.diagnostic import acorr_ljungbox

from felfw.identify.declared import STEP_S, WINDOW_S, DeclaredModel, RunPart
from felfw.identify.floor import MIN_SPREAD, SIGNALS

LAG_S = 2.0
BINS = 4


def whiteness(residual: np.ndarray, run: np.ndarray, files: list[str]) -> list[dict]:
    """Ljung-Box per run on the non-overlapping windows' residuals."""
    step = max(1, int(round(WINDOW_S / STEP_S)))
    out = []
    for i, f in enumerate(files):
        e = residual[run == i][::step]
        lags = min(10, len(e) // 5)
        if lags < 1:
            out.append({"file": f, "windows": int(len(e)), "lags": 0, "p_value": None})
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            p = float(acorr_ljungbox(e, lags=[lags], return_df=True)["lb_pvalue"].iloc[0])
        out.append({"file": f, "windows": int(len(e)), "lags": lags, "p_value": float(f"{p:.3g}") if math.isfinite(p) else None})
    return out


def cross_correlation(residual: np.ndarray, run: np.ndarray, signals: dict[str, np.ndarray]) -> dict[str, dict]:
    """Per signal: the largest |correlation| of the residual with the signal at a lag within
    +-LAG_S (the signal leading for a positive lag), both demeaned within each run."""
    max_lag = int(round(LAG_S / STEP_S))
    out = {}
    for name, x in signals.items():
        if not np.isfinite(x).all() or np.ptp(x) < MIN_SPREAD[name]:
            continue
        best = (0.0, 0)
        for lag in range(-max_lag, max_lag + 1):
            num = den_e = den_x = 0.0
            for g in np.unique(run):
                e = residual[run == g]
                v = x[run == g]
                e, v = e - e.mean(), v - v.mean()
                if lag > 0:
                    e, v = e[lag:], v[:-lag]
                elif lag < 0:
                    e, v = e[:lag], v[-lag:]
                num += float(e @ v)
                den_e += float(e @ e)
                den_x += float(v @ v)
            r = num / math.sqrt(den_e * den_x) if den_e > 0 and den_x > 0 else 0.0
            if abs(r) > abs(best[0]):
                best = (r, lag)
        out[name] = {"correlation": round(best[0], 3), "lag_s": round(best[1] * STEP_S, 2)}
    return out


@dataclass
class BinMean:
    label: str
    mean_Nm: float
    se_Nm: float
    windows: int
    runs: int

    def as_dict(self) -> dict:
        se = round(self.se_Nm, 1) if math.isfinite(self.se_Nm) else None  # one window, one run: unknown
        return {"bin": self.label, "mean_Nm": round(self.mean_Nm, 1), "se_Nm": se, "windows": self.windows, "runs": self.runs}


def _bin_mean(e: np.ndarray, run: np.ndarray, label: str) -> BinMean:
    runs = np.unique(run)
    if len(runs) > 1:  # the runs' own means scatter: a bin mean is no better than that
        per_run = np.array([e[run == g].mean() for g in runs])
        se = float(per_run.std(ddof=1) / math.sqrt(len(runs)))
    else:
        se = float(e.std(ddof=1) / math.sqrt(len(e))) if len(e) > 1 else float("nan")
    return BinMean(label, float(e.mean()), se, int(len(e)), int(len(runs)))


def conditional_means(residual: np.ndarray, run: np.ndarray, direction: np.ndarray, signals: dict[str, np.ndarray]) -> dict[str, object]:
    out: dict[str, object] = {}
    dirs = []
    for d, label in ((1, "lifting"), (-1, "lowering")):
        m = direction == d
        if m.any():
            dirs.append(_bin_mean(residual[m], run[m], label).as_dict())
    out["direction"] = dirs
    for name, x in signals.items():
        unit, k = SIGNALS[name]
        per: dict[str, list[dict]] = {}
        for d, label in ((1, "lifting"), (-1, "lowering")):
            m = direction == d
            v = x[m]
            if not m.any() or not np.isfinite(v).all() or np.ptp(v) < MIN_SPREAD[name]:
                continue
            edges = np.quantile(v, np.linspace(0, 1, BINS + 1))
            rows = []
            for i in range(BINS):
                b = (v >= edges[i]) & ((v < edges[i + 1]) if i < BINS - 1 else (v <= edges[i + 1]))
                if b.sum() >= 2:
                    rows.append(_bin_mean(residual[m][b], run[m][b], f"{edges[i] * k:.4g}..{edges[i + 1] * k:.4g} {unit}").as_dict())
            per[label] = rows
        if per:
            out[name] = per
    return out


def window_directions(parts: list[RunPart]) -> np.ndarray:
    return np.concatenate([p.window_direction for p in parts]) if parts else np.zeros(0)


def diagnose(model: DeclaredModel, parts: list[RunPart], residual: np.ndarray, run: np.ndarray, signals: dict[str, np.ndarray]) -> dict:
    """The residual diagnostics of a fit on calibration parts (signals: floor.window_signals)."""
    white = whiteness(residual, run, [p.file for p in parts])
    alpha = 0.01
    rejected = [w for w in white if w["p_value"] is not None and w["p_value"] < alpha]
    return {
        "whiteness": {"test": "Ljung-Box on non-overlapping 1 s window residuals, per run", "alpha": alpha,
                      "runs_not_white": len(rejected), "runs": white},
        "cross_correlation": cross_correlation(residual, run, signals),
        "conditional_means": conditional_means(residual, run, window_directions(parts), signals),
    }
