"""The verdict's honesty: a family parameter the data cannot determine is held, not fitted out
of bounds; an effect that a later one explains is taken out again; and "explained" needs the
model to hold on calibration runs it was not fitted to (issue 15)."""

from __future__ import annotations

import numpy as np
import pytest

from felfw.config import load_config
from felfw.dataset import write_dataset
from felfw.estimation.regressors import PayloadRegressors
from felfw.identify.floor import HELD_OUT_RATIO, NoiseFloor, held_out
from felfw.identify.pipeline import identify


def _runs(n_runs=10, rows=30, seed=0):
    rng = np.random.default_rng(seed)
    run = np.repeat(np.arange(n_runs), rows)
    angle = np.concatenate([np.linspace(0.7, 2.2, rows) for _ in range(n_runs)])
    load = np.repeat(rng.uniform(0, 1000, n_runs), rows)
    A = np.column_stack([np.cos(angle), np.sin(angle), load * np.cos(angle)])  # N m per unit: a boom, a load
    return A, run, rng


def test_a_model_that_holds_on_unseen_runs_is_at_the_held_out_floor():
    A, run, rng = _runs()
    sigma = 40.0  # N m
    y = A @ np.array([5000.0, 800.0, 9.0]) + sigma * rng.standard_normal(len(run))
    h = held_out(A, y, run, NoiseFloor(sigma, len(y), A.shape[1]))
    assert h.runs == 10
    assert 0.85 < h.ratio < HELD_OUT_RATIO


def test_a_per_run_torque_fitted_in_sample_does_not_carry_over():
    """Each run's own offset (a load placed differently each time, 150 N m spread): a column
    per run fits every run it is fitted to exactly and predicts none it has not seen."""
    A, run, rng = _runs()
    sigma = 40.0
    offsets = 150.0 * rng.standard_normal(10)
    y = A @ np.array([5000.0, 800.0, 9.0]) + offsets[run] + sigma * rng.standard_normal(len(run))
    per_run = (run[:, None] == np.arange(10)[None, :]).astype(float)
    design = np.column_stack([A, per_run])
    fit, *_ = np.linalg.lstsq(design, y, rcond=None)
    in_sample = float(np.sqrt(np.mean((y - design @ fit) ** 2)))
    floor = NoiseFloor(sigma, len(y), design.shape[1])
    assert floor.at_floor(y - design @ fit, design.shape[1])  # the in-sample test alone would say "explained"
    assert in_sample < 1.1 * sigma
    assert held_out(design, y, run, floor).ratio > 2.0


@pytest.fixture(scope="module")
def rl60_gain(tmp_path_factory):
    """The SIL's dealer calibration runs on the RL-60 with a +3 % p1a gain error (felfw identify --sil -l RL-60)."""
    from felfw.identify.sil import EFFECTS, _with_scenarios
    from sim.recorder import record_runs, standard_runs

    out = tmp_path_factory.mktemp("rl60-gain")
    specs = _with_scenarios(standard_runs(("empty", "half", "full"), test_payloads=(), calibration_speeds=("slow", "fast")),
                            out / "scenarios", EFFECTS["pressure-gain"][0], "cal")
    runs = record_runs("RL-60", "bucket-200", specs, seed=0)
    ds = write_dataset(out / "data", "RL-60", "bucket-200", runs)
    return ds, PayloadRegressors.from_config(load_config("RL-60", "bucket-200"))


def test_rl60_p1a_gain_is_found_with_the_undetermined_p1b_gain_held(rl60_gain):
    """The rod-side gain trades one for one with the declared p1b seal friction (its column
    equals the friction's while lowering): fitted freely it went to +0.34, out of bounds, and a
    payload COG, a slope and a dictionary term took the gain's place."""
    ds, terms = rl60_gain
    ident = identify(ds, terms, discover=False)
    assert ident.selected == ["pressure_gain"]
    assert ident.verdict == "explained"
    values = {p["name"]: p for p in ident.as_dict()["added"][0]["parameters"]}
    assert abs(values["p1a_gain_error"]["value"] - 0.03) < 0.005
    assert "p1b_gain_error" not in values
    assert ident.augmented.parameter("p1b_gain_error") == 0.0
    assert ident.held_out_after.ratio < HELD_OUT_RATIO


def test_rl60_what_the_gain_first_took_is_taken_out_once_its_own_term_is_in(rl60_gain):
    """With pressure_gain withheld, forward selection first takes a payload COG and a slope for
    the gain error, then the dictionary's p1a*lever1 (the gain itself): the backward step
    takes the first two out again."""
    ds, terms = rl60_gain
    ident = identify(ds, terms, exclude=("pressure_gain",))
    assert ident.selected == ["p1a*lever1"]
    removed = [s.removed for s in ident.selection.steps if s.stage == "backward"]
    assert set(removed) >= {"payload_cog"}
    c = ident.as_dict()["added"][0]["parameters"][0]["value"]
    gain = c / terms.lift.area_a  # N m per (Pa m of lever): the gain times the piston area
    assert abs(gain - 0.03) < 0.005


@pytest.mark.slow
@pytest.mark.parametrize("loader", ["RL-80", "RL-60"])
def test_fleet_machines_get_a_true_verdict_and_nothing_out_of_bounds(tmp_path, loader):
    """Issue 15's fleet acceptance (docs/identify.md, "The fleet"): on fleet machines 1..3
    (every spread at once) nothing added is out of its bounds, "explained" only where the
    residual is at the floor in sample and on held-out runs, and only what passed the nested
    check of the choice is deployed (else the firmware keeps its own model). The p95 over 8
    machines is measured in the docs (python -m tests.identify.fleet_campaign), not here."""
    from felfw.identify.floor import FLOOR_RATIO
    from felfw.identify.sil import SilPlan, run_sil

    for k in (1, 2, 3):
        out = run_sil(SilPlan(loader=loader, machine=k, effect="none", method="moment"), tmp_path / f"m{k}")
        m = out["model"]
        if out["deployed"]:
            assert all(2 * e["folds_chosen"] > e["folds"] for e in m["nested"]["effects"] if e["deployed"]), m["nested"]
        else:
            assert not m["added"] and out["after"]["model"].startswith("moment"), out["after"]["model"]
        added = {p["name"] for a in m["added"] for p in a["parameters"]}
        assert not [v for v in m["out_of_bounds"] if v["parameter"] in added], (k, m["out_of_bounds"])
        if m["verdict"] == "explained":
            assert m["held_out"]["ratio"] <= 1.10, (k, m["held_out"])
        elif m["verdict"] == "nothing to explain":
            assert not m["added"]
        else:
            u = m["unexplained"]
            assert u["ratio"] > FLOOR_RATIO or u["held_out"]["ratio"] > 1.10, (k, u)
