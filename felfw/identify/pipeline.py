"""felfw identify, end to end on a data set: fit the declared model (by default the firmware's
own payload model) on the calibration runs, measure the noise floor, rank the library and add
what the data support within its physical bounds, propose discovered terms while structure
remains, say what is left and what it follows, and weigh every run with the firmware's model
(before) and the identified one (after; test runs are blinded, their truth only scores).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from felfw.dataset import Dataset
from felfw.errors import DataError
from felfw.estimation.identified import IdentifiedModel
from felfw.estimation.motion import RegionCriteria
from felfw.estimation.offline import (
    IDENTIFIED,
    PayloadCalibrationSet,
    RunEstimate,
    blinded_samples,
    calibrate_dataset,
    error_fs_pct,
    estimate_run,
)
from felfw.estimation.regressors import PayloadRegressors
from felfw.identify.declared import DeclaredModel, ModelSpec, RunPart, prepare_runs
from felfw.identify.design import Fit, fit, hac_lags
from felfw.identify.diagnostics import diagnose, window_directions
from felfw.identify.discovery import MAX_DISCOVERED, propose
from felfw.identify.estimate import model_of
from felfw.identify.floor import (
    FLOOR_RATIO,
    HELD_OUT_RATIO,
    HeldOut,
    NoiseFloor,
    follows,
    held_out,
    measure_floor,
    window_signals,
)
from felfw.identify.library import FAMILIES, Limits, _Held, by_family, library
from felfw.identify.nested import NestedCheck, label, nested_check
from felfw.identify.selection import COLLINEAR_CONDITION, Selection, Selector, Step, backward, forward_select, violations

# Fewer calibration windows than this per parameter cannot rank anything.
MIN_WINDOWS_PER_PARAMETER = 5
MIN_CALIBRATION_RUNS = 3
# the baseline when no machine config names payload.rls: Paper D's friction model, which the
# library's families and this module's tests are measured against. payload.rls's own default is
# now moment (felfw.estimation.methods); identify --sil runs that, and --model moment declares it.
FIRMWARE_DEFAULT_METHOD = "friction"


@dataclass(frozen=True)
class FirmwareModel:
    """The payload model the firmware runs on this machine: payload.rls's method and, when the
    machine config names one, its calibration file (else the firmware would be calibrated on
    these very calibration runs, by `felfw payload calibrate`)."""

    method: str = FIRMWARE_DEFAULT_METHOD
    calibration: PayloadCalibrationSet | None = None
    source: str = "Paper D's friction model (no machine config names payload.rls)"
    calibration_file: str | None = None

    def describe(self) -> dict:
        return {"method": self.method, "source": self.source,
                "calibration": self.calibration_file or "the data set's calibration runs (felfw payload calibrate)"}


@dataclass
class RunResult:
    file: str
    role: str
    truth_kg: float | None
    before: RunEstimate
    after: RunEstimate

    def error_fs_pct(self, est: RunEstimate, fs: float) -> float | None:
        if self.truth_kg is None or est.estimate_kg is None or not math.isfinite(est.estimate_kg):
            return None
        return error_fs_pct(est.estimate_kg, self.truth_kg, fs)

    def as_dict(self, fs: float) -> dict:
        out = {"file": self.file, "role": self.role, "estimate_before_kg": _r(self.before.estimate_kg, 2),
               "estimate_after_kg": _r(self.after.estimate_kg, 2), "std_before_kg": _r(self.before.std_kg, 2),
               "std_after_kg": _r(self.after.std_kg, 2),
               "direction": {1: "lifting", -1: "lowering"}.get(self.after.direction or self.before.direction or 0)}
        if self.truth_kg is not None:
            out["truth_kg"] = self.truth_kg
            out["error_before_fs_pct"] = _r(self.error_fs_pct(self.before, fs), 3)
            out["error_after_fs_pct"] = _r(self.error_fs_pct(self.after, fs), 3)
        problems = [p for p in (self.before.problem, self.after.problem) if p]
        if problems:
            out["problem"] = "; ".join(dict.fromkeys(problems))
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
    floor: NoiseFloor
    firmware: FirmwareModel
    before_weighing: str  # what weighed the runs "before"
    augmented: IdentifiedModel  # the after model (the -o file)
    runs: list[RunResult]
    diagnostics_before: dict
    diagnostics_after: dict
    discovery: list[dict] = field(default_factory=list)
    out_of_bounds_before: list[dict] = field(default_factory=list)
    out_of_bounds_after: list[dict] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    held_out_before: HeldOut | None = None
    held_out_after: HeldOut | None = None
    follows_held_out: list[dict] = field(default_factory=list)
    found: list = field(default_factory=list)  # what the selection on all calibration runs chose (beyond forced)
    nested: NestedCheck | None = None  # the nested cross-validation of that choice: what passed is added (deployed)

    @property
    def before(self) -> Fit:
        return self.selection.baseline

    @property
    def after(self) -> Fit:
        return self.selection.final

    @property
    def added(self) -> list:
        """The candidates added beyond the declared (and forced) model, in order."""
        forced = len(self.spec.added)
        return self.after.effects[forced:]

    @property
    def selected(self) -> list[str]:
        """Families added; a discovered term by its formula."""
        return [c.name if c.family == "discovered" else c.family for c in self.added]

    @property
    def deployed(self) -> dict:
        """Whether the model file carries anything beyond the baseline, and why (the nested gate)."""
        if self.added:
            return {"deployed": True, "why": self.nested.why if self.nested else "deployed without the nested check (nest=False)"}
        if not self.found:
            return {"deployed": False, "why": "nothing found: the deployed model is the baseline"}
        return {"deployed": False, "why": f"found {', '.join(label(c) for c in self.found)}, but {self.nested.why}: "
                                          "the deployed model is the baseline"}

    @property
    def after_model(self) -> str:
        return self.augmented.describe()

    def ratio(self, f: Fit) -> float:
        return self.floor.ratio(f.residual, len(f.names))

    @property
    def verdict(self) -> str:
        if not self.added:
            return "nothing to explain" if self.ratio(self.before) <= FLOOR_RATIO else "unexplained"
        return "explained" if self.ratio(self.after) <= FLOOR_RATIO and self.held_out_after.at_floor else "partly explained"

    @property
    def generalises(self) -> bool:
        """Whether what the after model fitted holds on calibration runs it was not fitted to."""
        return self.held_out_after.at_floor

    def unexplained(self) -> dict | None:
        if self.verdict not in ("unexplained", "partly explained"):
            return None
        in_sample = self.ratio(self.after) <= FLOOR_RATIO
        # at the floor in sample but not on held-out runs: what the held-out residual follows
        f = self.diagnostics_after["follows"] if not in_sample else self.follows_held_out
        return {"follows": [x["signal"] for x in f], "residual_rms_Nm": round(self.after.rms_Nm, 1),
                "floor_rms_Nm": round(self.floor.rms(len(self.after.names)), 1), "ratio": round(self.ratio(self.after), 3),
                "held_out": self.held_out_after.as_dict(), "detail": f,
                **({} if not in_sample else {"why": "at the floor on the runs it was fitted to, above it on runs held out"})}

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
        chosen = {c.key for c in self.added}
        out = []
        for s in self.selection.first_ranking:
            d = s.as_dict()
            out.append({"name": d.pop("name"), "family": d.pop("family"), "score": d.pop("score"), "selected": s.key in chosen, **d})
        return out

    def _fit_dict(self, f: Fit, model: str, which: str, oob: list[dict]) -> dict:
        held = self.held_out_before if which == "before" else self.held_out_after
        return {"model": model, "residual_rms_Nm": round(f.rms_Nm, 2),
                "floor_rms_Nm": round(self.floor.rms(len(f.names)), 2), "floor_ratio": round(self.ratio(f), 3),
                "held_out": held.as_dict(),
                **self.summary(which), "parameters": _params(f), "out_of_bounds": oob,
                "diagnostics": self.diagnostics_before if which == "before" else self.diagnostics_after}

    def as_dict(self) -> dict:
        fs = self.full_scale_kg
        baseline = self._fit_dict(self.before, self.spec.text, "before", self.out_of_bounds_before)
        baseline.update(families=sorted(self.model.families), weighing=self.before_weighing, firmware=self.firmware.describe())
        return {
            "full_scale_kg": fs,
            "loader": self.loader,
            "implement": self.implement,
            "verdict": self.verdict,
            "unexplained": self.unexplained(),
            "baseline": baseline,
            "candidates": self.candidates(),
            "selected": list(self.selected),
            "found": [label(c) for c in self.found],
            "deployed": self.deployed["deployed"],
            "deployed_why": self.deployed["why"],
            "nested": self.nested.as_dict() if self.nested else None,
            "added": [{"family": c.family, "name": c.name, "parameters": [p for p in _params(self.after) if p["name"] in c.params],
                       **({"held_at_zero": list(c.held), "held_why": c.why} if isinstance(c, _Held) else {})}
                      for c in self.added],
            "after": {**self._fit_dict(self.after, self.after_model, "after", self.out_of_bounds_after),
                      "weighing": "the identified model (felfw payload estimate --calibration MODEL.yaml)"},
            "out_of_bounds": self.selection.out_of_bounds,
            "held": self.selection.held,
            "not_offered": dict(self.selection.unavailable),
            "discovery": list(self.discovery),
            "steps": [s.as_dict() for s in self.selection.steps],
            "runs": [r.as_dict(fs) for r in self.runs],
            "calibration": {"runs": len(self.calibration), "windows": int(len(self.before.residual)),
                            "directions": [("lifting" if d > 0 else "lowering") for d in self.model.directions]},
            "floor": {"sigma_Nm": round(self.floor.sigma_Nm, 2), "method": self.floor.method,
                      "smooth_sigma_Nm": _r(self.floor.smooth_sigma_Nm, 2), "difference_sigma_Nm": _r(self.floor.difference_sigma_Nm, 2),
                      "windows": self.floor.windows, "dof_used": self.floor.dof_used, "at_floor_ratio": FLOOR_RATIO},
            "notes": list(self.notes),
        }

    def model_document(self, dataset: str) -> dict:
        """The -o file: the augmented model and where it came from."""
        doc = self.augmented.as_dict()
        doc["identified"] = {"dataset": dataset, "verdict": self.verdict, "added": list(self.selected),
                             "found": [label(c) for c in self.found], "deployed": self.deployed["deployed"],
                             "deployed_why": self.deployed["why"],
                             "residual_rms_Nm": round(self.after.rms_Nm, 2), "floor_rms_Nm": round(self.floor.rms(len(self.after.names)), 2),
                             "max_test_error_fs_pct": self.summary("after").get("max_error_fs_pct")}
        return doc


def _params(f: Fit) -> list[dict]:
    return [{"name": p["name"], "value": float(f"{p['value']:.6g}"), "std": float(f"{p['std']:.3g}")} for p in f.parameters()]


@dataclass(frozen=True)
class PayloadCalibration:
    """The payload tool's calibration identify takes and where it came from (baseline.weighing's words)."""

    calset: PayloadCalibrationSet
    source: str


def _payload_calibration(ds: Dataset, terms: PayloadRegressors, method: str, firmware: FirmwareModel,
                         required: bool) -> PayloadCalibration | None:
    """The payload tool's calibration of method: the machine's when it has one of that method,
    else as `felfw payload calibrate` makes it from these calibration runs. Where the runs
    cannot make it: required (the firmware's own model weighs "before"), one line saying why;
    else None (the declared model takes its method's default columns, DeclaredModel)."""
    if firmware.calibration is not None and method in firmware.calibration.methods:
        return PayloadCalibration(firmware.calibration, f"calibration {firmware.calibration_file or 'of the machine config'}")
    try:
        return PayloadCalibration(calibrate_dataset(ds, terms, only=(method,)),
                                  "calibrated on the calibration runs as `felfw payload calibrate` does")
    except DataError as exc:
        if not required:
            return None
        why = str(exc).removeprefix(f"{ds.root}: ")
        if firmware.calibration is not None:  # a calibration is named, but not of this method
            where = (f"{firmware.calibration_file or 'the machine config'}'s calibration has no {method} model; "
                     "name one that has in the machine config (-c)")
        else:
            where = "name its calibration file in the machine config (-c)"
        raise DataError(f"{ds.root}: the firmware's {method} model cannot be calibrated on these calibration runs as "
                        f"`felfw payload calibrate` does ({why}); {where} or declare the model to identify (--model)") from None


def _firmware_weighs_before(spec: ModelSpec, firmware: FirmwareModel) -> bool:
    """Whether the declared model is the firmware's own, which then weighs "before" as the firmware is calibrated."""
    return spec.text == firmware.method


def _before_model(ds: Dataset, terms: PayloadRegressors, spec: ModelSpec, firmware: FirmwareModel,
                  identified: IdentifiedModel, made: PayloadCalibration | None) -> tuple[IdentifiedModel, str]:
    """The model that weighs "before" and how: the firmware's own, as the firmware calibrates it
    (made: _payload_calibration required it), when the declared model is the firmware's; the
    declared model as identified otherwise."""
    if not _firmware_weighs_before(spec, firmware):
        return identified, f"the declared model {spec.text} as identified (felfw payload estimate --calibration)"
    how = f"the firmware's {firmware.method} model, {made.source} (felfw payload estimate)"
    return IdentifiedModel.from_calibration(terms, ds.loader, ds.implement, made.calset.methods[firmware.method],
                                            identified.temperature_ref_degC), how


def _declared_bounds(model: DeclaredModel, limits: Limits) -> dict:
    return {b.parameter: b for c in library() for b in c.bounds(model, limits)}


def select(model: DeclaredModel, cal: list[RunPart], lib: list, forced: list, lags: int, limits: Limits, full_scale_kg: float,
           discover: bool, floor: NoiseFloor | None = None) -> tuple[Selection, NoiseFloor, list[dict]]:
    """The whole choice on calibration runs cal: the library's forward selection, discovery while
    the residual stays above the floor (measured on cal unless given), the backward step. Run
    on all calibration runs for the model, and on each fold's for the nested check of the choice
    (felfw.identify.nested)."""
    sel = forward_select(model, cal, lib, forced, lags, limits)
    floor = floor or measure_floor(sel.baseline.block.X, sel.baseline.block.target, cal)
    discovery: list[dict] = []
    if discover:
        placebo = next(c for c in lib if c.family == "none")
        selector = Selector(model, cal, lags, limits)
        final = sel.final
        for _ in range(MAX_DISCOVERED):
            if floor.at_floor(final.residual, len(final.names)):
                break
            proposed, info = propose(model, cal, final, full_scale_kg)
            discovery.append(info)
            if not proposed:
                break
            final2, steps = selector.run(final, proposed, placebo, info["alpha"], "discovery", max_added=1)
            sel.steps += steps
            info["kept"] = [c.name for c in final2.effects[len(final.effects):]]
            if final2 is final:
                break
            final = final2
        sel.final = final
    alphas = {st.chosen: next(x.alpha for x in st.ranking if x.key == st.chosen) for st in sel.steps if st.chosen}
    sel.final, back = backward(model, cal, sel.final, len(forced), alphas, lags)
    sel.steps += back
    return sel, floor, discovery


def identify(ds: Dataset, terms: PayloadRegressors, model_text: str | None = None, firmware: FirmwareModel | None = None,
             limits: Limits = Limits(), criteria: RegionCriteria = RegionCriteria(), discover: bool = True,
             exclude: tuple[str, ...] = (), nest: bool = True) -> Identification:
    """Identify what the declared model misses in a data set (see the module docstring).
    exclude: library families withheld (what the tool says of an effect its library lacks).
    nest: the nested cross-validation of the choice gates what is deployed (felfw.identify.nested);
    without it every effect the selection on all runs finds is deployed (as before the check)."""
    firmware = firmware or FirmwareModel()
    spec = ModelSpec.parse(model_text or firmware.method, FAMILIES)
    samples = {r.file: blinded_samples(r, criteria, terms.relief_pressure_Pa) for r in ds.runs}  # as `felfw payload` takes them
    parts, notes = prepare_runs(ds, criteria, samples, terms)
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
    made = _payload_calibration(ds, terms, spec.method, firmware, required=_firmware_weighs_before(spec, firmware))
    model = DeclaredModel(terms, spec, cal, made.calset.methods[spec.method] if made is not None else None)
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
    unknown = sorted(set(exclude) - set(FAMILIES))
    if unknown:
        raise DataError(f"exclude: unknown family {unknown[0]!r}")
    lib = [c for c in library() if c.family not in exclude]
    sel, floor, discovery = select(model, cal, lib, forced, lags, limits, terms.full_scale_kg, discover)
    for fam in exclude:
        sel.unavailable[fam] = "withheld from the library"
    found = list(sel.final.effects[len(forced):])
    nested = None
    if nest and found:
        nested = nested_check(model, cal, sel.final, len(forced), floor,
                              lambda parts: select(model, parts, lib, forced, lags, limits, terms.full_scale_kg, discover, floor)[0], lags)
        if len(nested.deployed) < len(found):
            out = [c for c in found if c not in nested.deployed]
            sel.steps.append(Step([e.key for e in sel.final.effects], [], None,
                                  "not deployed (nested cross-validation of the choice): " + nested.why, stage="nested",
                                  removed=", ".join(c.key for c in out)))
            sel.final = fit(model, cal, list(forced) + nested.deployed, lags) if nested.deployed else sel.baseline
            notes.append(f"found on all calibration runs: {', '.join(label(c) for c in found)}; "
                         + (f"deployed: {', '.join(label(c) for c in nested.deployed)}" if nested.deployed else
                            "nothing deployed, the model is the baseline") + f" ({nested.why})")
    for s in sel.first_ranking[:1]:
        if s.not_distinguishable_from and s.significant:
            notes.append(f"{s.family} is not distinguishable on this data from {', '.join(s.not_distinguishable_from)}: they "
                         "explain the same residual; the one with fewer parameters ranks first")
    for step in sel.steps:
        if step.chosen:
            top = next(s for s in step.ranking if s.key == step.chosen)
            if any(h["passed"] and h["family"] == top.family for h in step.held):
                continue  # the ill-determined parameters are held; the note would describe the family before
            if top.condition > COLLINEAR_CONDITION:
                notes.append(f"{top.name if top.family == 'discovered' else top.family}: its columns are nearly inside the model's "
                             f"(condition number {top.condition:.3g}): its parameters are weakly determined, even where its effect is clear")
    for h in sel.held:
        notes.append(f"{h['family']}: the data do not determine {', '.join(h['held_at_zero'])} within its physical range "
                     f"({h['why']}): held at 0 (no error), the rest fitted" + ("" if h["passed"] else "; the rest does not pass on its own"))
    for o in sel.out_of_bounds:
        v = o["violations"][0]
        notes.append(f"{o['name'] if o['family'] == 'discovered' else o['family']} passed the statistics (p = {o['p_value']}) only with "
                     f"{v['parameter']} = {v['value']:g}, {v['by']:g} outside its bound {v['bound']} ({v['why']}): not added")
    before_model, how = _before_model(ds, terms, spec, firmware, model_of(model, sel.baseline, ds.loader, ds.implement), made)
    added = len(sel.final.effects) > len(forced)
    # nothing added: the firmware's model is the answer, as it weighs today
    augmented = model_of(model, sel.final, ds.loader, ds.implement) if added else before_model
    keep = {p.file for p in cal + tests}
    runs = [RunResult(r.file, r.role, r.payload_kg, estimate_run(r, terms, before_model, IDENTIFIED, samples=samples[r.file]),
                      estimate_run(r, terms, augmented, IDENTIFIED, samples=samples[r.file])) for r in ds.runs if r.file in keep]
    sig = window_signals(model, cal)
    direction = window_directions(cal)
    diag_before = diagnose(model, cal, sel.baseline.residual, sel.baseline.block.run, sig)
    diag_before["follows"] = follows(sel.baseline.residual, direction, sig, lags)
    diag_after = diagnose(model, cal, sel.final.residual, sel.final.block.run, sig)
    diag_after["follows"] = follows(sel.final.residual, direction, sig, lags)
    bounds = _declared_bounds(model, limits)
    held_before, held_after = (held_out(f.design(), f.block.target, f.block.run, floor) for f in (sel.baseline, sel.final))
    ident = Identification(ds.loader, ds.implement, terms.full_scale_kg, spec, model, cal, tests, sel, floor, firmware, how,
                           augmented, runs, diag_before, diag_after, discovery, violations(sel.baseline, bounds),
                           violations(sel.final, bounds), notes, held_before, held_after,
                           follows(held_after.residual, direction, sig, lags), found, nested)
    if ident.added and ident.ratio(ident.after) <= FLOOR_RATIO and not held_after.at_floor:
        lead = f", most of all {ident.follows_held_out[0]['signal']}" if ident.follows_held_out else ""
        notes.append(f"partly explained: at the floor on the runs it was fitted to ({ident.ratio(ident.after):.2f}), but on each "
                     f"calibration run predicted from the others the residual is {held_after.ratio:.2f} x what the floor's noise "
                     f"leaves there (above {HELD_OUT_RATIO:g}){lead}: what was added does not carry over to runs it has not seen")
    if ident.added and nested is not None and not nested.choice_holds:
        o = nested.overall
        notes.append(f"the choice made without each calibration run in turn does not beat the baseline on the run it did not see "
                     f"(held-out torque RMS {o['held_out_rms_baseline_Nm']} -> {o['held_out_rms_selected_Nm']} N m, blind weighing "
                     f"RMS {o['weighing_rms_baseline_kg']} -> {o['weighing_rms_selected_kg']} kg): some folds choose otherwise; what "
                     "is deployed passed with and without it in every fold's choice (nested.effects)")
    if ident.verdict in ("unexplained", "partly explained") and "why" not in ident.unexplained():
        u = ident.unexplained()
        lead = f", most of all {u['follows'][0]}" if u["follows"] else ""
        rest = ("what was added leaves it there" if ident.verdict == "partly explained" else
                "no family of the library and no dictionary term explains it within its bounds and tests")
        notes.append(f"{ident.verdict}: the residual ({u['residual_rms_Nm']:g} N m) stays {u['ratio']:.2f} x the noise floor "
                     f"({u['floor_rms_Nm']:g} N m){lead}; {rest}")
    return ident
