"""What a fit leaves: residual diagnostics, grouped by run.

All on the fit's window residuals (felfw.identify.design.windows: one-second means every half
second inside each constant-velocity region):

- whiteness: the Ljung-Box test (statsmodels) on each run's residual decimated to
  non-overlapping windows, so that the test sees the model's misfit, not the windows' overlap;
- cross-correlation with the signals an effect would follow (boom speed, boom angle, lift
  pressure, oil temperature, pitch, lift-cylinder stroke) at lags up to LAG_S, within runs;
- conditional means: the mean residual by direction (lifting / lowering), by boom-angle bin,
  by lift-pressure bin, by oil-temperature bin and by pitch bin, with standard errors from the
  run-to-run scatter where a bin spans several runs.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from statsmodels.stats.diagnostic import acorr_ljungbox

from felfw.identify.declared import STEP_S, WINDOW_S, DeclaredModel, RunPart

DEG = math.pi / 180.0
LAG_S = 2.0
BINS = 4
# A signal must vary at least this much over the calibration to be binned or correlated.
MIN_SPREAD = {"theta1_dot": 0.5 * DEG, "theta1": 2 * DEG, "p1a": 2e5, "temperature": 5.0, "pitch": 1 * DEG, "x1": 0.02}
SIGNALS = {  # name -> (display unit, factor from SI)
    "theta1_dot": ("deg/s", 1 / DEG), "theta1": ("deg", 1 / DEG), "p1a": ("bar", 1e-5), "temperature": ("degC", 1.0),
    "pitch": ("deg", 1 / DEG), "x1": ("m", 1.0),
}


def window_signals(model: DeclaredModel, parts: list[RunPart]) -> dict[str, np.ndarray]:
    """Window means of the measured signals the diagnostics use, stacked like design.build()."""
    out: dict[str, list[np.ndarray]] = {n: [] for n in SIGNALS}
    for p in parts:
        s = p.windowed(p.full)
        for n in SIGNALS:
            out[n].append(np.asarray(model.terms.lift.position(s.theta1) if n == "x1" else getattr(s, n), dtype=float))
    return {n: np.concatenate(v) for n, v in out.items()}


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
        return {"bin": self.label, "mean_Nm": round(self.mean_Nm, 1), "se_Nm": round(self.se_Nm, 1), "windows": self.windows,
                "runs": self.runs}


def _bin_mean(e: np.ndarray, run: np.ndarray, label: str) -> BinMean:
    runs = np.unique(run)
    if len(runs) > 1:  # the runs' own means scatter: a bin mean is no better than that
        per_run = np.array([e[run == g].mean() for g in runs])
        se = float(per_run.std(ddof=1) / math.sqrt(len(runs)))
    else:
        se = float(e.std(ddof=1) / math.sqrt(len(e))) if len(e) > 1 else float("nan")
    return BinMean(label, float(e.mean()), se, int(len(e)), int(len(runs)))


def conditional_means(residual: np.ndarray, run: np.ndarray, direction: np.ndarray, signals: dict[str, np.ndarray]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    dirs = []
    for d, label in ((1, "lifting"), (-1, "lowering")):
        m = direction == d
        if m.any():
            dirs.append(_bin_mean(residual[m], run[m], label).as_dict())
    out["direction"] = dirs
    for name in ("theta1", "p1a", "temperature", "pitch"):
        x = signals[name]
        if not np.isfinite(x).all() or np.ptp(x) < MIN_SPREAD[name]:
            continue
        unit, k = SIGNALS[name]
        edges = np.quantile(x, np.linspace(0, 1, BINS + 1)) if name != "theta1" else np.linspace(x.min(), x.max(), BINS + 1)
        rows = []
        for i in range(BINS):
            m = (x >= edges[i]) & ((x < edges[i + 1]) if i < BINS - 1 else (x <= edges[i + 1]))
            if m.sum() >= 2:
                rows.append(_bin_mean(residual[m], run[m], f"{edges[i] * k:.3g}..{edges[i + 1] * k:.3g} {unit}").as_dict())
        out[name] = rows
    return out


def window_directions(parts: list[RunPart]) -> np.ndarray:
    return np.concatenate([p.window_direction for p in parts]) if parts else np.zeros(0)


def diagnose(model: DeclaredModel, parts: list[RunPart], residual: np.ndarray, run: np.ndarray) -> dict:
    """The residual diagnostics of a fit on calibration parts."""
    sig = window_signals(model, parts)
    white = whiteness(residual, run, [p.file for p in parts])
    alpha = 0.01
    rejected = [w for w in white if w["p_value"] is not None and w["p_value"] < alpha]
    return {
        "whiteness": {"test": "Ljung-Box on non-overlapping 1 s window residuals, per run", "alpha": alpha,
                      "runs_not_white": len(rejected), "runs": white},
        "cross_correlation": cross_correlation(residual, run, sig),
        "conditional_means": conditional_means(residual, run, window_directions(parts), sig),
    }
