"""The data-set recorder: simulated runs written in the CSV + dataset.json format of loaders.md
(through felfw.dataset.write_dataset). Calibration runs lift and lower with known payloads;
test runs lift only (their payload is ground truth for scoring).

The columns are what the firmware would log: the measured signals (with the sensors' noise,
resolution and any scenario errors), the valve commands, and the true payload.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Literal

import numpy as np

from felfw.dataset import Dataset, Run, write_dataset
from felfw.errors import UserError
from sim.runs import run_scenario, sim_config

COLUMNS = ("theta1", "theta2", "p1a", "p1b", "p2a", "p2b", "x1", "x2", "u1", "u2", "ps", "ppb", "pitch", "roll", "rpm",
           "temperature", "payload_kg")


@dataclass
class RunSpec:
    scenario: str
    payload: float | str  # empty | half | full | kg: constant over the run
    role: Literal["calibration", "test"]
    file: str | None = None
    seed: int | None = None
    duration_s: float | None = None


def record_run(loader: str, implement: str, spec: RunSpec, *, seed: int = 0, effects: str = "scenario",
               plant: dict[str, Any] | None = None, controllers: dict[str, Any] | None = None) -> Run:
    """Simulate one run and return it as a felfw.dataset.Run (file name, role, known payload)."""
    run_seed = seed if spec.seed is None else spec.seed
    cfg = sim_config(loader, implement, spec.scenario, seed=run_seed, payload=spec.payload, effects=effects,
                     plant=plant, controllers=controllers)
    result = run_scenario(cfg, spec.duration_s, record=COLUMNS)
    data = {"t": result.t, **{c: result.trace[c] for c in COLUMNS}}
    payload_kg = float(data["payload_kg"][0])
    if np.ptp(data["payload_kg"]) > 0:
        raise UserError(f"scenario {spec.scenario}: the payload changes during the run; a data-set run needs one known payload")
    prefix = "cal" if spec.role == "calibration" else "test"
    name = spec.file or f"{prefix}-{spec.scenario}-{payload_kg:.0f}kg-s{run_seed}.csv"
    meta = {"scenario": spec.scenario, "seed": run_seed, "effects": effects}
    return Run(name, spec.role, payload_kg, data, meta)


def record_dataset(path: str | Path, loader: str, implement: str, runs: Iterable[RunSpec], *, seed: int = 0,
                   effects: str = "scenario", plant: dict[str, Any] | None = None,
                   controllers: dict[str, Any] | None = None) -> Dataset:
    """Simulate every run and write the data set folder; returns the written Dataset."""
    recorded = [record_run(loader, implement, r, seed=seed + i, effects=effects, plant=plant, controllers=controllers)
                for i, r in enumerate(runs)]
    meta = {"generator": "felfw sim", "effects": effects, "plant": plant or {}}
    return write_dataset(path, loader, implement, recorded, meta=meta)


def standard_runs(calibration_payloads=("empty", "half", "full"), test_payloads=(0.2, 0.45, 0.7, 0.9),
                  full_scale_kg: float = 1.0, lift="lift-medium", lower="lower-medium",
                  test_lifts=("lift-slow", "lift-medium", "lift-fast")) -> list[RunSpec]:
    """Calibration: a lift and a lowering per known payload. Test: lifts only, payloads given as
    fractions of full scale (full_scale_kg) or names, cycling through the lift speeds."""
    runs = []
    for p in calibration_payloads:
        runs += [RunSpec(lift, p, "calibration"), RunSpec(lower, p, "calibration")]
    for i, p in enumerate(test_payloads):
        kg = p if isinstance(p, str) else round(float(p) * full_scale_kg, 1)
        runs.append(RunSpec(test_lifts[i % len(test_lifts)], kg, "test"))
    return runs
