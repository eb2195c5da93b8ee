"""Offline payload calibration and estimation over a data set (felfw.dataset).

Only ``calibration`` runs are ever fitted; ``test`` runs are blinded (payload and truth columns
removed) before they reach an estimator, so their truth can only be used for scoring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from felfw.dataset import Dataset, Run
from felfw.errors import DataError
from felfw.estimation.interpolation import InterpolationBaseline, effective_pressure
from felfw.estimation.regressors import PayloadRegressors
from felfw.estimation.motion import RegionCriteria, Region, constant_velocity_regions, derivatives, sample_period
from felfw.estimation.methods import IDENTIFIED  # noqa: F401  (a model from `felfw identify -o`: it holds its own method)
from felfw.estimation.quasi_static import METHODS, LiftCalibration, MotionSamples, QuasiStaticModel, calibrate, estimate

ALL_METHODS = (*METHODS, "interpolation")
MOTIONS = ("auto", "lift", "lower")
CALIBRATION_FORMAT = "felfw/payload-calibration/v1"


def run_samples(run: Run, criteria: RegionCriteria = RegionCriteria(),
                relief_Pa: float | None = None) -> tuple[MotionSamples, list[Region]]:
    """All samples of a run (with derivatives from the angles) and its constant-velocity regions
    (without the samples at relief, given the relief setting relief_Pa)."""
    t = run.t
    regions, v1 = constant_velocity_regions(t, run["theta1"], criteria, run["p1a"], run["p1b"], relief_Pa)
    v2, _ = derivatives(t, run["theta2"], criteria.window_s)
    _, a1 = derivatives(t, run["theta1"], criteria.accel_window_s)
    _, a2 = derivatives(t, run["theta2"], criteria.accel_window_s)
    zeros = np.zeros(len(t))
    s = MotionSamples(
        theta1=run["theta1"],
        theta2=run["theta2"],
        p1a=run["p1a"],
        p1b=run["p1b"],
        p2a=run["p2a"],
        p2b=run["p2b"],
        theta1_dot=v1,
        theta2_dot=v2,
        theta1_ddot=a1,
        theta2_ddot=a2,
        pitch=run.data.get("pitch", zeros),
        roll=run.data.get("roll", zeros),
        temperature=run.data.get("temperature", np.full(len(t), np.nan)),
        dt_s=sample_period(t, run.file),
    )
    return s, regions


def steady(s: MotionSamples, regions: list[Region], direction: int) -> MotionSamples | None:
    idx = [np.arange(r.start, r.stop) for r in regions if r.direction == direction]
    return s.select(np.concatenate(idx)) if idx else None


def choose_direction(regions: list[Region], motion: str) -> int | None:
    """'lift' -> +1, 'lower' -> -1, 'auto' -> lifting if the run lifts steadily, else lowering."""
    dirs = {r.direction for r in regions}
    if motion == "lift":
        return 1 if 1 in dirs else None
    if motion == "lower":
        return -1 if -1 in dirs else None
    return 1 if 1 in dirs else (-1 if -1 in dirs else None)


@dataclass
class PayloadCalibrationSet:
    """Every method's calibration from one data set's calibration runs."""

    loader: str
    implement: str
    full_scale_kg: float
    methods: dict[str, LiftCalibration]
    baseline: InterpolationBaseline | None
    runs: list[str]
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {
            "format": CALIBRATION_FORMAT,
            "loader": self.loader,
            "implement": self.implement,
            "full_scale_kg": self.full_scale_kg,
            "calibration_runs": list(self.runs),
            "methods": {k: v.as_dict() for k, v in self.methods.items()},
            "interpolation": self.baseline.as_dict() if self.baseline else None,
            "notes": list(self.notes),
        }

    @classmethod
    def from_dict(cls, d: dict, where: str) -> "PayloadCalibrationSet":
        if not isinstance(d, dict) or d.get("format") != CALIBRATION_FORMAT:
            raise DataError(f"{where}: not a payload calibration (expected format: {CALIBRATION_FORMAT})")
        try:
            methods = {k: LiftCalibration.from_dict(v, where) for k, v in d["methods"].items()}
            base = d.get("interpolation")
            return cls(
                str(d["loader"]),
                str(d["implement"]),
                float(d["full_scale_kg"]),
                methods,
                InterpolationBaseline.from_dict(base, where) if base else None,
                [str(x) for x in d.get("calibration_runs", [])],
                [str(x) for x in d.get("notes", [])],
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise DataError(f"{where}: malformed payload calibration ({exc})") from None


def calibrate_dataset(ds: Dataset, terms: PayloadRegressors, criteria: RegionCriteria = RegionCriteria(),
                      only=METHODS) -> PayloadCalibrationSet:
    """Calibrate every method (or those given) on the data set's calibration runs (never on a test run)."""
    cal_runs = ds.calibration_runs
    if not cal_runs:
        raise DataError(f"{ds.root}/dataset.json: no calibration runs (role 'calibration' with a known payload_kg)")
    motions, payloads, directions, used = [], [], [], []
    lifts: dict[str, tuple[float, MotionSamples]] = {}
    for run in cal_runs:
        s, regions = run_samples(run, criteria, terms.relief_pressure_Pa)
        parts = [(d, steady(s, regions, d)) for d in (1, -1)]
        parts = [(d, p) for d, p in parts if p is not None]
        if not parts:
            continue
        used.append(run.file)
        for d, p in parts:
            motions.append(p)
            payloads.append(float(run.payload_kg))
            directions.append([d])
            if d == 1 and run.file not in lifts:
                lifts[run.file] = (float(run.payload_kg), p)
    if not motions:
        raise DataError(f"{ds.root}: no calibration run has a constant-velocity lift or lowering")
    notes = []
    methods = {}
    for method in only:
        model = QuasiStaticModel.for_calibrating(terms, method)
        use = range(len(motions))
        if method == "paper-c":  # no friction: lifting and lowering torques differ by twice the friction
            use = [i for i in use if directions[i] == [1]] or list(use)
        methods[method] = calibrate(model, [motions[i] for i in use], [payloads[i] for i in use], [directions[i] for i in use])
        if "rank" in methods[method].extra:
            notes.append(
                f"{method}: the calibration runs determine only {methods[method].extra['rank']} of "
                f"{len(methods[method].names)} parameters (vary speed, tool angle and load more)"
            )
    if -1 not in {d for ds_ in directions for d in ds_}:
        notes.append("calibration runs hold no steady lowering: friction methods cannot estimate in lowering")
    baseline = _record_baseline(lifts, terms, notes)
    return PayloadCalibrationSet(ds.loader, ds.implement, terms.full_scale_kg, methods, baseline, used, notes)


def _record_baseline(lifts: dict[str, tuple[float, MotionSamples]], terms: PayloadRegressors, notes: list[str]) -> InterpolationBaseline | None:
    """The first empty lift and the first lift with the heaviest known payload, as a commercial kit records them."""
    empty = [(f, s) for f, (m, s) in lifts.items() if m == 0.0]
    loaded = [(m, f, s) for f, (m, s) in lifts.items() if m > 0.0]
    if not empty or not loaded:
        notes.append("interpolation baseline needs an empty and a loaded calibration lift")
        return None
    heaviest = max(m for m, _, _ in loaded)
    _, _, sl = next(x for x in loaded if x[0] == heaviest)
    _, se = empty[0]
    ratio = terms.lift.area_b / terms.lift.area_a
    return InterpolationBaseline.record(
        (se.theta1, effective_pressure(se.p1a, se.p1b, ratio)), (sl.theta1, effective_pressure(sl.p1a, sl.p1b, ratio)), heaviest, ratio
    )


@dataclass
class RunEstimate:
    file: str
    estimate_kg: float | None
    std_kg: float | None
    direction: int | None = None
    n_samples: int = 0
    problem: str | None = None


def blinded_samples(run: Run, criteria: RegionCriteria = RegionCriteria(),
                    relief_Pa: float | None = None) -> tuple[MotionSamples, list[Region]]:
    """What every method estimates a run from: the blinded run's samples and its
    constant-velocity regions (compute once when several methods weigh the same run)."""
    return run_samples(run.blinded(), criteria, relief_Pa)


def estimate_run(
    run: Run,
    terms: PayloadRegressors,
    cal,
    method: str,
    motion: str = "auto",
    criteria: RegionCriteria = RegionCriteria(),
    samples: tuple[MotionSamples, list[Region]] | None = None,
) -> RunEstimate:
    """Estimate one run's payload with one method of a PayloadCalibrationSet, or with an
    identified model (method IDENTIFIED, cal an IdentifiedModel). The run is blinded first;
    samples, when given, are blinded_samples(run, criteria) computed already."""
    if method not in ALL_METHODS and method != IDENTIFIED:
        raise DataError(f"unknown method {method!r} (expected one of {', '.join(ALL_METHODS)})")
    if motion not in MOTIONS:
        raise DataError(f"unknown motion {motion!r} (expected one of {', '.join(MOTIONS)})")
    s, regions = samples if samples is not None else blinded_samples(run, criteria, terms.relief_pressure_Pa)
    direction = choose_direction(regions, motion)
    if direction is None:
        what = {"auto": "lifting or lowering", "lift": "lifting", "lower": "lowering"}[motion]
        return RunEstimate(run.file, None, None, problem=f"no constant-velocity {what}")
    sel = steady(s, regions, direction) if method != IDENTIFIED else None
    try:
        if method == IDENTIFIED:  # its corrections (a channel delay) work on the whole run
            index = np.concatenate([np.arange(r.start, r.stop) for r in regions if r.direction == direction])
            est = cal.estimate(s, run.t, index, direction)
            return RunEstimate(run.file, est.mass_kg, est.std_kg, direction, est.n_samples)
        if method == "interpolation":
            if cal.baseline is None:
                raise DataError("the calibration has no interpolation baseline (needs an empty and a loaded lift)")
            if direction != cal.baseline.direction:
                raise DataError("the interpolation curves were recorded lifting; they do not apply to lowering")
            p = effective_pressure(sel.p1a, sel.p1b, cal.baseline.area_ratio)
            m, sd, n = cal.baseline.estimate(sel.theta1, p)
            return RunEstimate(run.file, m, sd, direction, n)
        if method not in cal.methods:
            raise DataError(f"the calibration holds no method {method!r}")
        c = cal.methods[method]
        est = estimate(QuasiStaticModel.for_calibration(terms, c), sel, c, direction)
        return RunEstimate(run.file, est.mass_kg, est.std_kg, direction, est.n_samples)
    except DataError as exc:
        return RunEstimate(run.file, None, None, direction, problem=str(exc))


def error_fs_pct(estimate_kg: float, truth_kg: float, full_scale_kg: float) -> float:
    """loaders.md: error in % FS = 100 |estimate - truth| / FS."""
    return 100.0 * abs(estimate_kg - truth_kg) / full_scale_kg


def summarise(errors: list[float]) -> dict:
    e = np.asarray([x for x in errors if x is not None and math.isfinite(x)])
    if not len(e):
        return {"n": 0}
    return {"n": int(len(e)), "max_error_fs_pct": round(float(e.max()), 3), "rms_error_fs_pct": round(float(np.sqrt(np.mean(e**2))), 3)}


def test_run_figures(ds: Dataset, terms: PayloadRegressors, methods, criteria: RegionCriteria = RegionCriteria()) -> dict:
    """Every method calibrated on the data set's calibration runs (the dealer's procedure), then
    scored on its test runs: {"max_error_fs_pct": {method: max |error| % FS or None},
    "no_estimate": {method: test runs it gave no estimate for}, "runs": [{file, truth_kg,
    error_fs_pct: {method: value or None}}]}."""
    cal = calibrate_dataset(ds, terms, criteria, only=tuple(m for m in methods if m in METHODS))
    rows = []
    for run in ds.test_runs:
        samples = blinded_samples(run, criteria, terms.relief_pressure_Pa)
        errs = {}
        for method in methods:
            est = estimate_run(run, terms, cal, method, "auto", criteria, samples)
            ok = est.estimate_kg is not None and run.payload_kg is not None
            errs[method] = round(error_fs_pct(est.estimate_kg, run.payload_kg, terms.full_scale_kg), 4) if ok else None
        rows.append({"file": run.file, "truth_kg": run.payload_kg, "error_fs_pct": errs})
    worst, missing = {}, {}
    for method in methods:
        ok = [abs(r["error_fs_pct"][method]) for r in rows if r["error_fs_pct"][method] is not None]
        worst[method] = round(max(ok), 4) if ok else None
        missing[method] = len(rows) - len(ok)
    return {"max_error_fs_pct": worst, "no_estimate": missing, "runs": rows}
