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
from felfw.estimation.quasi_static import METHODS, MotionSamples, QuasiStaticModel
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
PRESSURES = ("p1a", "p1b", "p2a", "p2b")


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
    run (None for a test run: its truth is kept apart, in truth_kg, for scoring only)."""

    file: str
    role: str
    full: MotionSamples
    t: np.ndarray
    index: np.ndarray
    direction: np.ndarray
    payload_kg: float | None
    truth_kg: float | None
    columns: tuple[str, ...]  # the columns the run's CSV had
    starts: np.ndarray = None  # type: ignore[assignment]
    stops: np.ndarray = None  # type: ignore[assignment]
    medians: dict = None  # type: ignore[assignment]  # pressure -> window medians of the measured pressure
    instruments: dict = None  # type: ignore[assignment]  # pressure -> window values of its instrument
    # design.build's rows and columns of this run, per corrections state: the nested check
    # repeats the selection once per fold on the same runs (felfw.identify.nested)
    memo: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.starts is None:
            self.starts, self.stops = windows(self.index, self.direction, self.full.dt_s)
        if self.medians is None:
            used = self.full.select(self.index)
            self.medians = {n: np.array([np.median(getattr(used, n)[a:b]) for a, b in zip(self.starts, self.stops)])
                            for n in PRESSURES}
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

    def windowed(self, full: MotionSamples) -> MotionSamples:
        """The (corrected) run signals as one sample per window: means of the used samples,
        and for the pressures the medians of the measured ones (corrections never change a
        pressure). A pressure transducer cannot read below zero: where a chamber is near tank
        pressure (the rod side while an overrunning load is lowered) its noise is clipped on
        one side and the mean reading is biased upwards by a good part of the noise; the median
        of clipped noise is not, while the true pressure is above zero."""
        used = full.select(self.index)
        vals = {}
        for f in fields(MotionSamples):
            if f.name == "dt_s":
                continue
            vals[f.name] = self.medians[f.name] if f.name in PRESSURES else window_means(getattr(used, f.name), self.starts, self.stops)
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
        out = {n: np.array(self.medians[n], dtype=float) for n in PRESSURES}
        for g in np.unique(region):
            m = region == g
            x = th[m]
            span = float(np.ptp(x))
            x = (x - float(np.mean(x))) / (span if span > 0 else 1.0)
            V = np.vander(x, min(INSTRUMENT_DEGREE, max(0, int(m.sum()) - 2)) + 1)
            for n in PRESSURES:
                coef, *_ = np.linalg.lstsq(V, self.medians[n][m], rcond=None)
                out[n][m] = V @ coef
        return out


def prepare_runs(ds: Dataset, criteria: RegionCriteria = RegionCriteria(), samples: dict | None = None) -> tuple[list[RunPart], list[str]]:
    """The calibration and test runs' constant-velocity samples, and one note per run that has
    none. samples: file -> blinded_samples(run) computed already (the same signals and
    regions: the payload column is no signal)."""
    parts, notes = [], []
    for run in ds.runs:
        truth = run.payload_kg
        seen = run if run.role == "calibration" else run.blinded()
        s, regions = samples[run.file] if samples is not None else run_samples(seen, criteria)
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
                             float(run.payload_kg) if run.role == "calibration" else None, truth, tuple(run.columns)))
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
    """The declared model's regression for a data set's runs: y = X theta + m r + e (N m)."""

    def __init__(self, terms: PayloadRegressors, spec: ModelSpec, calibration: list[RunPart]) -> None:
        self.terms = terms
        self.spec = spec
        dirs = sorted({int(d) for p in calibration for d in np.unique(p.direction)})
        self.directions = dirs
        removed = set(spec.removed)
        cannot = sorted(removed - METHOD_FAMILIES[spec.method])
        if cannot:
            raise UserError(f"--model {spec.text}: the {spec.method} model has no {', '.join(cannot)} to take out")
        self.qs = QuasiStaticModel(terms, spec.method, viscous="viscous_friction" not in removed, inertia="inertia" not in removed)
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

    def regression(self, s: MotionSamples, inst: MotionSamples) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y, X, r) (N m, N m per parameter, N m/kg): y from the measured samples s, the
        columns from the same samples with instrumented pressures (instrumented())."""
        y, X, r = self.qs.regression(inst, self.directions)
        if s is not inst:  # y from the measured samples; the same call serves both when they are one
            y = self.qs.regression(s, self.directions)[0]
        return y, X[:, self._keep], r
