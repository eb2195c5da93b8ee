"""Shared fixtures: loader models and small synthetic data sets (tests/payload/synthetic.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from felfw.config import load_config
from felfw.dataset import Dataset
from felfw.estimation.offline import calibrate_dataset
from felfw.estimation.regressors import PayloadRegressors
from felfw.model import LoaderModel

from .synthetic import synthetic_run

# An operator's calibration session: empty and known loads, a few speeds and tool angles,
# lifting and lowering (deg/s, deg world tool angle).
CALIBRATION_PLAN = [
    (0.0, 8.0, 0.0, False),  # the empty and loaded lifts a commercial kit records: same conditions
    (0.9, 8.0, 0.0, False),
    (0.5, 8.0, -10.0, False),
    (0.0, 4.0, 15.0, False),
    (0.9, 13.0, -10.0, False),
    (0.3, 10.0, 15.0, False),
    (0.0, 12.0, 0.0, True),
    (0.7, 12.0, 0.0, True),
]
# Test lifts across the envelope: 3-15 deg/s, tool angle -15..+20 deg.
TEST_PLAN = [(0.25, 3.0, -15.0), (0.6, 15.0, 20.0), (0.85, 6.0, 5.0), (0.1, 12.0, -10.0), (0.75, 9.0, 15.0), (0.45, 4.5, 20.0)]


def machine(loader: str, implement: str):
    cfg = load_config(loader, implement)
    model = LoaderModel.from_config(cfg)
    return model, PayloadRegressors(model)


def synthetic_dataset(loader: str, implement: str, seed: int = 0) -> Dataset:
    model, regs = machine(loader, implement)
    fs = regs.full_scale_kg
    runs = [
        synthetic_run(model, f"cal-{i:02d}.csv", "calibration", round(f * fs), speed_deg_s=v, gamma_deg=g, lower=lo, seed=seed + i)
        for i, (f, v, g, lo) in enumerate(CALIBRATION_PLAN)
    ]
    runs += [
        synthetic_run(model, f"lift-{i:02d}.csv", "test", round(f * fs), speed_deg_s=v, gamma_deg=g, seed=seed + 100 + i)
        for i, (f, v, g) in enumerate(TEST_PLAN)
    ]
    return Dataset(Path("."), loader, implement, runs)


def cavitating_tilt_dataset(offsets_bar=(1.0, -0.5, 1.0, -2.0)) -> Dataset:
    """RL-80 + bucket: the dealer's plan (three loads x three speeds x sim.dealer's tool angles,
    lifting and lowering) and TEST_PLAN's lifts, where a loaded lift's tilt b chamber cavitates
    (-0.97 bar gauge; 3 bar otherwise) and the transducers saturate at 0 bar."""
    model, regs = machine("RL-80", "bucket-200")
    fs = regs.full_scale_kg
    angles = ((0.0, 15.0, -5.0), (15.0, -5.0, 0.0), (-5.0, 0.0, 15.0))  # sim.dealer.PAYLOAD_TOOL_ANGLES
    plan = [(f, v, g, lower) for f, gs in zip((0.0, 0.5, 0.9), angles) for v, g in zip((3.0, 6.0, 12.0), gs)
            for lower in (False, True)]

    def run(i, role, f, speed, gamma, lower=False):
        b = -0.97 if f > 0 and not lower else 3.0
        return synthetic_run(model, f"{role}-{i:02d}.csv", role, round(f * fs), speed_deg_s=speed, gamma_deg=gamma, lower=lower,
                             seed=700 + i, offsets_bar=offsets_bar, tilt_b_bar=b, pressure_floor_bar=0.0)

    runs = [run(i, "calibration", *p) for i, p in enumerate(plan)]
    runs += [run(50 + i, "test", f, v, g) for i, (f, v, g) in enumerate(TEST_PLAN)]
    return Dataset(Path("."), "RL-80", "bucket-200", runs)


@pytest.fixture(scope="session")
def rl80_bucket():
    model, regs = machine("RL-80", "bucket-200")
    ds = synthetic_dataset("RL-80", "bucket-200")
    return model, regs, ds, calibrate_dataset(ds, regs)


@pytest.fixture(scope="session")
def rl60_fork():
    model, regs = machine("RL-60", "pallet-fork")
    ds = synthetic_dataset("RL-60", "pallet-fork", seed=1000)
    return model, regs, ds, calibrate_dataset(ds, regs)
