"""The declared model: one of the payload estimator's quasi-static models (eq. 5.1-5.2,
felfw.estimation.quasi_static), less some of its effects or with some library effects forced in.

``--model`` spells it ``METHOD[-family ...][+family ...]``: ``friction`` (Paper D) is identify's
default baseline without a machine config; ``friction-pressure_friction`` is the same with Coulomb and
viscous friction only; ``paper-c+inertia`` is Paper C with the library's inertia terms. Every
column of a payload model belongs to one family of the library vocabulary
(felfw.identify.library.FAMILIES), so "what the declared model already has" and "what a
candidate would add" are the same names.

The samples are the payload tool's: constant-velocity regions of each run
(felfw.estimation.offline.run_samples), lifting and lowering for calibration runs, and for test
runs the direction the payload tool would weigh in. Everything here is in SI units.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, fields, replace

import numpy as np

from felfw.dataset import Dataset
from felfw.errors import UserError
from felfw.estimation.motion import RegionCriteria
from felfw.estimation.offline import choose_direction, run_samples
from felfw.estimation.quasi_static import (
    CHAMBERS,
    METHODS,
    READING_NOISE_PA,
    SATURATION_TOLERANCE_PA,
    LiftCalibration,
    MotionSamples,
    QuasiStaticModel,
    read_pressures,
    run_readings,
)
from felfw.estimation.regressors import PayloadRegressors

# The baseline is the model the firmware runs: the method and calibration the machine config's
# payload.rls names (felfw.cli.identify.firmware_model); without a config, Paper D's friction,
# which the library is measured against (payload.rls's own default is moment since 2026-12-24).
# A weaker declared model stays available with --model (e.g. friction-pressure_friction).
DEFAULT_MODEL = "friction"
# payload-model column name (suffix after lift_/tilt_) -> family
COLUMN_FAMILIES = {
    "coulomb_N": "coulomb_friction",
    "mu_a": "pressure_friction",
    "mu_b": "pressure_friction",
    "viscous_Ns_per_m": "viscous_friction",
    "stribeck_N": "coulomb_friction",  # the moment method's low-speed rise of the Coulomb level
    "force_bias_N": "pressure_offset",
    # a saturated chamber's transducer offset (quasi_static.saturated_offset_columns): the
    # offset the force bias takes up where the chamber reads
    "_offset_Pa": "pressure_offset",
}
GRAVITY_COLUMNS = ("M1MX1_kgm", "M1MY1_kgm")  # eq. 5.2's boom terms: every model has them
# the families each payload method has (those that data can take away: pressure_offset needs
# lifting and lowering, temperature an oil temperature column); paper-c's model has none of them
_FRICTION_MODEL_FAMILIES = frozenset({*COLUMN_FAMILIES.values(), "inertia", "temperature"})
METHOD_FAMILIES = {m: frozenset() if m == "paper-c" else _FRICTION_MODEL_FAMILIES for m in METHODS}
# Oil temperatures closer together than this over the calibration cannot show a temperature effect.
MIN_TEMPERATURE_SPREAD_DEGC = 5.0


def column_family(name: str) -> str:
    if name in GRAVITY_COLUMNS:
        return "gravity"
    for suffix, fam in COLUMN_FAMILIES.items():
        if name.endswith(suffix):
            return fam
    raise KeyError(name)


@dataclass(frozen=True)
class ModelSpec:
    """A parsed --model: the payload method, families taken out of it, families forced in."""

    method: str
    removed: tuple[str, ...] = ()
    added: tuple[str, ...] = ()

    @property
    def text(self) -> str:
        return self.method + "".join(f"-{f}" for f in self.removed) + "".join(f"+{f}" for f in self.added)

    @classmethod
    def parse(cls, text: str, families: tuple[str, ...]) -> ModelSpec:
        text = (text or DEFAULT_MODEL).strip()
        method = next((m for m in sorted(METHODS, key=len, reverse=True) if text == m or text.startswith(m + "-") or text.startswith(m + "+")), None)
        if method is None:
            raise UserError(f"--model {text}: expected a payload method ({', '.join(METHODS)}) optionally followed by -family / +family")
        rest = text[len(method):]
        removed, added = [], []
        for op, fam in re.findall(r"([+-])([^+-]*)", rest):
            if fam not in families or fam == "none":
                raise UserError(f"--model {text}: unknown family {fam!r} (families: {', '.join(f for f in families if f != 'none')})")
            (removed if op == "-" else added).append(fam)
        if "".join(op + f for op, f in re.findall(r"([+-])([^+-]*)", rest)) != rest:
            raise UserError(f"--model {text}: cannot read {rest!r} (write METHOD-family+family)")
        both = set(removed) & set(added)
        if both:
            raise UserError(f"--model {text}: {', '.join(sorted(both))} is both removed and added")
        return cls(method, tuple(dict.fromkeys(removed)), tuple(dict.fromkeys(added)))


# The quasi-static model explains the slow part of the torque: the regression works on one-second
# windows of each constant-velocity region, every half second (overlapping). Averaging keeps
# the transducers' white noise and the boom's hydraulic oscillation (a few Hz on its oil
# springs) out of both sides of the regression.
WINDOW_S = 1.0
STEP_S = 0.5
# Degree of the per-region polynomial in the boom angle that instruments the pressures.
INSTRUMENT_DEGREE = 3
PRESSURES = CHAMBERS
# A window half or more of whose readings sit at the transducer's floor reads the floor (its
# median), unless the firmware's reading of it lies below the floor by more than this many
# standard deviations of a window mean's noise (noise / sqrt(readings)): then that reading.
# A chamber at the floor itself (the nominal plant's rod side while lowering: cavitation at
# 0 bar gauge, 50 % clipped) reads within noise of it, and its median, the floor, is exact; one
# that the noise hides below it (RL-80 fleet machine 2's p2b, 0.68 bar under the floor behind a
# transducer 1.28 bar low, 92 % clipped) reads 0.68 bar high at the floor. At 3 stds a chamber
# at the floor passes for one below it in 0.5 % of its windows (tests/identify's eleven nominal
# sets: none of their 6664 windows, 2421 of them lowering).
BELOW_FLOOR_STDS = 3.0


def windows(index: np.ndarray, direction: np.ndarray, dt_s: float, window_s: float = WINDOW_S,
            step_s: float = STEP_S) -> tuple[np.ndarray, np.ndarray]:
    """(start, stop) positions, into a run's used samples, of the windows: inside each
    constant-velocity region (never across a gap or a change of direction), window_s long
    every step_s; a region shorter than a window is one window."""
    w = max(1, int(round(window_s / dt_s)))
    st = max(1, int(round(step_s / dt_s)))
    breaks = np.flatnonzero((np.diff(index) != 1) | (np.diff(direction) != 0)) + 1
    edges = np.concatenate([[0], breaks, [len(index)]])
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


@dataclass
class RunPart:
    """One run's samples for identification.

    full: every sample of the run (derivatives from the angles); index: the constant-velocity
    samples used; direction: +1 lifting / -1 lowering of each used sample; starts/stops: the
    windows (positions into the used samples); payload_kg: the known payload of a calibration
    run (None for a test run: its truth is kept apart, in truth_kg, for scoring only).
    floor_Pa, noise_Pa: the transducers' range bottom and noise (PayloadRegressors), by which
    the firmware reads a run's readings at the floor as saturated or clipped."""

    file: str
    role: str
    full: MotionSamples
    t: np.ndarray
    index: np.ndarray
    direction: np.ndarray
    payload_kg: float | None
    truth_kg: float | None
    columns: tuple[str, ...]  # the columns the run's CSV had
    floor_Pa: float | None = None  # gauge Pa; None: the range unknown, every reading at face value
    noise_Pa: float | None = None
    starts: np.ndarray = None  # type: ignore[assignment]
    stops: np.ndarray = None  # type: ignore[assignment]
    pressures: dict = None  # type: ignore[assignment]  # pressure -> window means of the readings as the firmware takes them
    saturated: dict = None  # type: ignore[assignment]  # chamber -> share of each window's readings saturated; {}: no reading is
    instruments: dict = None  # type: ignore[assignment]  # pressure -> window values of its instrument
    # design.build's rows and columns of this run, per corrections state: the nested check
    # repeats the selection once per fold on the same runs (felfw.identify.nested)
    memo: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.starts is None:
            self.starts, self.stops = windows(self.index, self.direction, self.full.dt_s)
        if self.pressures is None:
            self.pressures, self.saturated = self._window_pressures()
        if self.instruments is None:
            self.instruments = self._instruments()

    def __len__(self) -> int:
        """Number of windows."""
        return int(self.starts.size)

    @property
    def window_direction(self) -> np.ndarray:
        return self.direction[self.starts]

    @property
    def window_t(self) -> np.ndarray:
        return window_means(self.t[self.index], self.starts, self.stops)

    @property
    def window_region(self) -> np.ndarray:
        """Which constant-velocity region each window lies in (0, 1, ...)."""
        breaks = np.flatnonzero((np.diff(self.index) != 1) | (np.diff(self.direction) != 0)) + 1
        return np.searchsorted(breaks, self.starts, side="right")

    def _readings(self) -> tuple[dict, dict]:
        """The used samples' pressures as the firmware reads them, and per chamber which were
        saturated ({} where none is).

        A transducer cannot read below its range's bottom. Where a chamber sits near it (the rod
        side while an overrunning load is lowered, a supply side starved by ESL) its noise is
        clipped on one side; where it cavitates the reading stays at the floor. The payload
        model tells the two apart on a run's consecutive readings and reads a clipped reading
        as the clipped noise's mean, a saturated one as the cavitation pressure
        (quasi_static.run_readings, read_pressures): read here with the same code, on the
        samples calibrate() and estimate() take (a run's steady samples of one direction), so
        that every window mean is of what the firmware weighs."""
        read = {n: np.array(getattr(self.full, n)[self.index], dtype=float) for n in PRESSURES}
        saturated: dict = {}
        for d in np.unique(self.direction):
            m = self.direction == d
            s, floor = run_readings(self.full.select(self.index[m]), self.floor_Pa, self.noise_Pa)
            s = read_pressures(s, floor)
            for n in PRESSURES:
                read[n][m] = getattr(s, n)
            for c, sat in floor.items():
                if np.any(sat):
                    saturated.setdefault(c, np.zeros(len(self.index), dtype=bool))[m] = sat
        return read, saturated

    def _window_pressures(self) -> tuple[dict, dict]:
        """Each pressure per window, and per chamber the share of each window's readings the
        firmware took as saturated where the window takes the firmware's reading ({}: nowhere).

        The median of the readings, robust to the transducers' noise, where fewer than half of
        them sit at the floor: the clipped ones lie below it, and so do the firmware's readings
        of them (_readings). Where half or more do, the median is the floor: the window reads
        the floor, or the mean of the firmware's readings (what its least squares weighs) where
        that lies clearly below the floor (BELOW_FLOOR_STDS)."""
        read, saturated = self._readings()
        n = (self.stops - self.starts).astype(float)
        noise = READING_NOISE_PA if self.noise_Pa is None else self.noise_Pa
        out, shares = {}, {}
        for c in PRESSURES:
            raw = getattr(self.full, c)[self.index]
            median = np.array([np.median(read[c][a:b]) for a, b in zip(self.starts, self.stops)])
            if self.floor_Pa is None:
                out[c] = median
                continue
            at = (np.abs(raw - self.floor_Pa) <= SATURATION_TOLERANCE_PA).astype(float)
            mean = window_means(read[c], self.starts, self.stops)
            floor_median = window_means(at, self.starts, self.stops) >= 0.5
            below = floor_median & (mean < self.floor_Pa - BELOW_FLOOR_STDS * noise / np.sqrt(n))
            out[c] = np.where(below, mean, np.where(floor_median, self.floor_Pa, median))
            if c in saturated and below.any():
                shares[c] = np.where(below, window_means(saturated[c].astype(float), self.starts, self.stops), 0.0)
        return out, shares

    def windowed(self, full: MotionSamples) -> MotionSamples:
        """The (corrected) run signals as one sample per window: means of the used samples, the
        pressures as the firmware reads them (_readings; corrections never change a pressure)."""
        used = full.select(self.index)
        vals = {}
        for f in fields(MotionSamples):
            if f.name == "dt_s":
                continue
            vals[f.name] = self.pressures[f.name] if f.name in PRESSURES else window_means(getattr(used, f.name), self.starts, self.stops)
        return MotionSamples(**vals, dt_s=full.dt_s)

    def instrumented(self, ws: MotionSamples) -> MotionSamples:
        """Window samples with each pressure replaced by its instrument."""
        return replace(ws, **self.instruments)

    def _instruments(self) -> dict:
        """Each pressure's least-squares polynomial in the boom angle over each region (degree
        INSTRUMENT_DEGREE), at the windows.

        The measured torque y is built from the measured pressures, so a regressor built from
        the same pressures carries y's own measurement noise and "explains" it (errors in
        variables: a pressure-gain column built that way finds a gain in noise-only data). The
        polynomial is an instrument in the two-stage least-squares sense: it keeps the
        pressure's slow course through the motion, which is what the quasi-static model
        explains, and it is built from the angle, whose noise is independent of the pressures'."""
        th = window_means(self.full.theta1[self.index], self.starts, self.stops)
        region = self.window_region
        out = {n: np.array(self.pressures[n], dtype=float) for n in PRESSURES}
        for g in np.unique(region):
            m = region == g
            x = th[m]
            span = float(np.ptp(x))
            x = (x - float(np.mean(x))) / (span if span > 0 else 1.0)
            V = np.vander(x, min(INSTRUMENT_DEGREE, max(0, int(m.sum()) - 2)) + 1)
            for n in PRESSURES:
                coef, *_ = np.linalg.lstsq(V, self.pressures[n][m], rcond=None)
                out[n][m] = V @ coef
        return out


def prepare_runs(ds: Dataset, criteria: RegionCriteria = RegionCriteria(), samples: dict | None = None,
                 terms: PayloadRegressors | None = None) -> tuple[list[RunPart], list[str]]:
    """The calibration and test runs' constant-velocity samples, and one note per run that has
    none. samples: file -> blinded_samples(run) computed already (the same signals and
    regions: the payload column is no signal). terms: the machine's, whose transducer range
    and noise read the readings at the floor (None: at face value)."""
    floor = (terms.pressure_floor_Pa, terms.pressure_noise_Pa) if terms is not None else (None, None)
    parts, notes = [], []
    for run in ds.runs:
        truth = run.payload_kg
        seen = run if run.role == "calibration" else run.blinded()
        s, regions = samples[run.file] if samples is not None else \
            run_samples(seen, criteria, terms.relief_pressure_Pa if terms is not None else None)
        if run.role == "calibration":
            use = list(regions)
        else:
            d = choose_direction(regions, "auto")
            use = [r for r in regions if r.direction == d] if d is not None else []
        if not use:
            notes.append(f"{run.file}: no constant-velocity lifting or lowering; left out")
            continue
        index = np.concatenate([np.arange(r.start, r.stop) for r in use])
        direction = np.concatenate([np.full(r.stop - r.start, r.direction) for r in use])
        parts.append(RunPart(run.file, run.role, s, run.t, index, direction,
                             float(run.payload_kg) if run.role == "calibration" else None, truth, tuple(run.columns), *floor))
    return parts, notes


def has_column(parts: list[RunPart], column: str) -> bool:
    return bool(parts) and all(column in p.columns for p in parts)


def temperature_spread(parts: list[RunPart]) -> float:
    """Range of the oil temperature over the used samples (degC), 0 without a temperature column."""
    if not has_column(parts, "temperature"):
        return 0.0
    temps = np.concatenate([p.full.temperature[p.index] for p in parts])
    return float(np.ptp(temps)) if temps.size and np.isfinite(temps).all() else 0.0


class DeclaredModel:
    """The declared model's regression for a data set's runs: y = X theta + m r + e (N m).

    firmware: the payload tool's calibration of the same method on these runs (or the
    machine's), whose optional columns the model takes: calibrate() keeps the Stribeck rise
    and a saturated chamber's transducer offset only where its runs determine them, so the
    baseline has the columns the firmware weighs with (None: the method's defaults, no
    saturated-offset column)."""

    def __init__(self, terms: PayloadRegressors, spec: ModelSpec, calibration: list[RunPart],
                 firmware: LiftCalibration | None = None) -> None:
        self.terms = terms
        self.spec = spec
        dirs = sorted({int(d) for p in calibration for d in np.unique(p.direction)})
        self.directions = dirs
        removed = set(spec.removed)
        cannot = sorted(removed - METHOD_FAMILIES[spec.method])
        if cannot:
            raise UserError(f"--model {spec.text}: the {spec.method} model has no {', '.join(cannot)} to take out")
        optional = {}
        if firmware is not None and firmware.method == spec.method:
            made = QuasiStaticModel.for_calibration(terms, firmware)
            optional = {"stribeck": made.stribeck, "floor_offsets": made.floor_offsets}
        self.qs = QuasiStaticModel(terms, spec.method, viscous="viscous_friction" not in removed, inertia="inertia" not in removed,
                                   **optional)
        names = self.qs.column_names(dirs)
        self._keep = [i for i, n in enumerate(names) if column_family(n) not in removed]
        self.names = [names[i] for i in self._keep]
        present = {column_family(n) for n in self.names} - {"gravity"}
        if self.qs.inertia:
            present.add("inertia")
        # the viscous friction follows the ISO VG 46 oil viscosity prior when the data have an oil temperature
        temps = [p.full.temperature[p.index] for p in calibration]
        has_temp = has_column(calibration, "temperature") and all(np.isfinite(x).all() for x in temps)
        self.temperature_ref_degC = float(np.mean(np.concatenate(temps))) if has_temp and temps else None
        if self.qs.viscous and has_temp and "temperature" not in removed:
            self.qs.temperature_ref_degC = self.temperature_ref_degC
            present.add("temperature")
        self.families = present

    def regression(self, s: MotionSamples, inst: MotionSamples, saturated: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y, X, r) (N m, N m per parameter, N m/kg): y from the measured window samples s,
        the columns from the same samples with instrumented pressures (instrumented()), both
        read as the firmware reads them (RunPart._readings); saturated: the run's
        RunPart.saturated, which the saturated-offset columns follow."""
        y, X, r = self.qs.regression_read(inst, self.directions, saturated)
        if s is not inst:  # y from the measured samples; the same call serves both when they are one
            y = self.qs.regression_read(s, self.directions, saturated)[0]
        return y, X[:, self._keep], r
