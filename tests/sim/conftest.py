"""Shared fixtures for the simulator and loader-model tests: the reference config sections."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
PAIRS = [("RL-80", "bucket-200"), ("RL-60", "pallet-fork")]


def sections(loader: str, implement: str) -> tuple[dict, dict]:
    """The `loader` and `implement` sections exactly as in deploy/ (independent of felfw.config)."""
    lo = yaml.safe_load((DEPLOY / "loaders" / f"{loader}.yaml").read_text())["loader"]
    im = yaml.safe_load((DEPLOY / "implements" / f"{implement}.yaml").read_text())["implement"]
    return lo, im


@pytest.fixture(params=PAIRS, ids=lambda p: f"{p[0]}+{p[1]}")
def model(request):
    from felfw.model import LoaderModel

    return LoaderModel.from_sections(*sections(*request.param))


def plant_for(loader: str, implement: str, params=None):
    from felfw.config import load_config
    from sim.plant import LoaderPlant

    return LoaderPlant.from_config(load_config(loader, implement), params)


def simulate(plant, seconds: float, dt: float = 0.01, record=("theta1", "theta2", "p1a", "p1b", "p2a", "p2b"), **inputs):
    """Advance with inputs held (u1=..., u2=..., rpm=...); returns {name: array} sampled every dt, and 't'."""
    import numpy as np

    for k, v in inputs.items():
        setattr(plant.inputs, k, v)
    n = int(round(seconds / dt))
    out = {name: np.empty(n) for name in (*record, "t")}
    for i in range(n):
        plant.advance(dt)
        tr = plant.truth()
        for name in record:
            out[name][i] = tr[name]
        out["t"][i] = plant.t
    return out
