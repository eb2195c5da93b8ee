"""felfw identify, end to end on a data set: fit the declared model on the calibration runs,
diagnose what it leaves, rank the library and add what the data support, refit, and weigh
every run with both models (test runs are blinded; their truth only scores).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from felfw.dataset import Dataset
from felfw.errors import DataError
from felfw.estimation.motion import RegionCriteria
from felfw.estimation.offline import error_fs_pct
from felfw.estimation.regressors import PayloadRegressors
from felfw.identify.declared import DeclaredModel, ModelSpec, RunPart, prepare_runs
from felfw.identify.design import Fit, hac_lags
from felfw.identify.diagnostics import diagnose
from felfw.identify.estimate import RunEstimate, estimate_run
from felfw.identify.library import FAMILIES, by_family, library
from felfw.identify.selection import COLLINEAR_CONDITION, Selection, forward_select

# Fewer calibration windows than this per parameter cannot rank anything.
MIN_WINDOWS_PER_PARAMETER = 5
MIN_CALIBRATION_RUNS = 3


@dataclass
class RunResult:
    file: str
    role: str
    truth_kg: float | None
    before: RunEstimate
    after: RunEstimate

    def error_fs_pct(self, est: RunEstimate, fs: float) -> float | None:
        if self.truth_kg is None or not math.isfinite(est.mass_kg):
            return None
        return error_fs_pct(est.mass_kg, self.truth_kg, fs)

    def as_dict(self, fs: float) -> dict:
        out = {"file": self.file, "role": self.role, "estimate_before_kg": _r(self.before.mass_kg, 2),
               "estimate_after_kg": _r(self.after.mass_kg, 2), "std_before_kg": _r(self.before.std_kg, 2),
               "std_after_kg": _r(self.after.std_kg, 2), "direction": "lifting" if self.after.direction > 0 else "lowering"}
        if self.truth_kg is not None:
            out["truth_kg"] = self.truth_kg
            out["error_before_fs_pct"] = _r(self.error_fs_pct(self.before, fs), 3)
            out["error_after_fs_pct"] = _r(self.error_fs_pct(self.after, fs), 3)
        return out


def _r(x, n):
    return None if x is None or not math.isfinite(x) else round(float(x), n)


@dataclass
class Identification:
    loader: str
    implement: str
    full_scale_kg: float
    spec: ModelSpec
    model: DeclaredModel
    calibration: list[RunPart]
    tests: list[RunPart]
    selection: Selection
    runs: list[RunResult]
    diagnostics_before: dict
    diagnostics_after: dict
    notes: list[str] = field(default_factory=list)

    @property
    def before(self) -> Fit:
        return self.selection.baseline

    @property
    def after(self) -> Fit:
        return self.selection.final

    @property
    def selected(self) -> list[str]:
        return self.selection.selected

    @property
    def after_model(self) -> str:
        return self.spec.text + "".join(f"+{f}" for f in self.selected)

    def test_errors(self, which: str) -> list[float]:
        fs = self.full_scale_kg
        out = []
        for r in self.runs:
            if r.role == "test":
                e = r.error_fs_pct(getattr(r, which), fs)
                if e is not None:
                    out.append(e)
        return out

    def summary(self, which: str) -> dict:
        e = self.test_errors(which)
        if not e:
            return {"test_runs_scored": 0}
        return {"test_runs_scored": len(e), "max_error_fs_pct": round(max(e), 3), "rms_error_fs_pct": round(float(np.sqrt(np.mean(np.square(e)))), 3)}

    def candidates(self) -> list[dict]:
        chosen = set(self.selected)
        out = []
        for s in self.selection.first_ranking:
            d = s.as_dict()
            out.append({"name": d.pop("name"), "family": d.pop("family"), "score": d.pop("score"), "selected": s.family in chosen, **d})
        return out

    def as_dict(self) -> dict:
        fs = self.full_scale_kg
        return {
            "full_scale_kg": fs,
            "loader": self.loader,
            "implement": self.implement,
            "baseline": {"model": self.spec.text, "residual_rms_Nm": round(self.before.rms_Nm, 2),
                         "families": sorted(self.model.families),
                         **self.summary("before"), "parameters": _params(self.before), "diagnostics": self.diagnostics_before},
            "candidates": self.candidates(),
            "selected": list(self.selected),
            "after": {"model": self.after_model, "residual_rms_Nm": round(self.after.rms_Nm, 2), **self.summary("after"),
                      "parameters": _params(self.after), "diagnostics": self.diagnostics_after},
            "not_offered": dict(self.selection.unavailable),
            "steps": [s.as_dict() for s in self.selection.steps],
            "runs": [r.as_dict(fs) for r in self.runs],
            "calibration": {"runs": len(self.calibration), "windows": int(len(self.before.residual)),
                            "directions": [("lifting" if d > 0 else "lowering") for d in self.model.directions]},
            "notes": list(self.notes),
        }


def _params(f: Fit) -> list[dict]:
    return [{"name": p["name"], "value": float(f"{p['value']:.6g}"), "std": float(f"{p['std']:.3g}")} for p in f.parameters()]


def identify(ds: Dataset, terms: PayloadRegressors, model_text: str | None = None,
             criteria: RegionCriteria = RegionCriteria()) -> Identification:
    """Identify what the declared model misses in a data set (see the module docstring)."""
    spec = ModelSpec.parse(model_text or "", FAMILIES)
    parts, notes = prepare_runs(ds, criteria)
    cal = [p for p in parts if p.role == "calibration"]
    tests = [p for p in parts if p.role == "test"]
    where = f"{ds.root}/dataset.json"
    if not ds.calibration_runs:
        raise DataError(f"{where}: no calibration runs (role 'calibration' with a known payload_kg): nothing to fit")
    if not cal:
        raise DataError(f"{ds.root}: no calibration run has a constant-velocity lift or lowering")
    if len(cal) < MIN_CALIBRATION_RUNS:
        raise DataError(f"{ds.root}: {len(cal)} calibration run{'s' if len(cal) > 1 else ''} with steady motion; identification "
                        f"needs at least {MIN_CALIBRATION_RUNS} (the cross-validation holds one run out at a time)")
    model = DeclaredModel(terms, spec, cal)
    forced = [by_family(f) for f in spec.added]
    for f in forced:
        why = f.unavailable(model, cal)
        if why:
            raise DataError(f"--model {spec.text}: cannot add {f.family}: {why}")
    lags = hac_lags()
    n_windows = sum(len(part) for part in cal)  # build() stacks one row per window
    n_params = len(model.names) + sum(f.k for f in forced)
    if n_windows < MIN_WINDOWS_PER_PARAMETER * (n_params + 1):
        raise DataError(f"{ds.root}: the calibration runs hold {n_windows} one-second windows of steady motion; "
                        f"{MIN_WINDOWS_PER_PARAMETER * (n_params + 1)} are needed for the {n_params} parameters of {spec.text} and a candidate")
    if len(cal) < 6:
        notes.append(f"{len(cal)} calibration runs: the grouped cross-validation has {len(cal)} folds only")
    if model.directions == [1] or model.directions == [-1]:
        notes.append("the calibration runs move in one direction only: pressure-proportional friction is collinear with the "
                     "payload's own torque and a constant force bias with the Coulomb friction; calibrate lifting and lowering")
    sel = forward_select(model, cal, library(), forced, lags)
    for s in sel.first_ranking[:1]:
        if s.not_distinguishable_from and s.significant:
            notes.append(f"{s.family} is not distinguishable on this data from {', '.join(s.not_distinguishable_from)}: they "
                         "explain the same residual; the one with fewer parameters ranks first")
    for step in sel.steps:
        if step.chosen:
            top = step.ranking[0]
            if top.condition > COLLINEAR_CONDITION:
                notes.append(f"{top.family}: its columns are nearly inside the model's (condition number {top.condition:.3g}): "
                             "its parameters are weakly determined, even where its effect is clear")
    runs = [RunResult(p.file, p.role, p.truth_kg if p.role == "test" else p.payload_kg,
                      estimate_run(model, p, sel.baseline, lags), estimate_run(model, p, sel.final, lags)) for p in cal + tests]
    order = {r.file: i for i, r in enumerate(ds.runs)}
    runs.sort(key=lambda r: order.get(r.file, 0))
    diag_before = diagnose(model, cal, sel.baseline.residual, sel.baseline.block.run)
    diag_after = diagnose(model, cal, sel.final.residual, sel.final.block.run)
    return Identification(ds.loader, ds.implement, terms.full_scale_kg, spec, model, cal, tests, sel, runs, diag_before, diag_after,
                          notes)
