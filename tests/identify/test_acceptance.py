"""Acceptance on the simulator's data sets, one hidden effect each (tests/identify/sim_sets.py):
the right family ranks first and is added, its parameter comes out near the value the
simulator was given, the test runs' payload error after is within 1 % FS, nothing systematic
is left; on the null set nothing is added."""

from __future__ import annotations

import math

import pytest

from felfw.identify.declared import DEFAULT_MODEL

from felfw.identify.library import Temperature

from .sim_sets import EFFECTS, HiddenEffect

DEG = math.pi / 180.0
GOAL_FS_PCT = 1.0
# After the right effect is added the residual is the sensor noise: within this factor of the null set's.
NOISE_FLOOR_FACTOR = 1.15


def _param(ident, name: str) -> dict:
    return next(p for p in ident.as_dict()["after"]["parameters"] if p["name"] == name)


def _area_a(sim_sets) -> float:
    return sim_sets.terms.lift.area_a


# effect -> (parameter, true value from the simulator's settings, tolerance), SI units
def _truth(sim_sets, effect: HiddenEffect):
    a = _area_a(sim_sets)
    return {
        "seal-friction": ("lift_mu_a", 1.5e-4 / a, 0.15 * 1.5e-4 / a),  # seal k (pa + pb): k / A_a per unit chamber force
        "boom-extra-mass": ("moving_mass_along_kg", 150.0 * 1.5, 0.3 * 225.0),
        "angle-offset": ("theta1_offset_rad", 1.0 * DEG, 0.2 * DEG),
        "pressure-offset": ("lift_force_bias_N", 5e5 * a, 0.1 * 5e5 * a),
        "pressure-gain": ("p1a_gain_error", 0.03, 0.005),
        "time-delay": ("pressure_lag_s", 0.1, 0.04),
        "ground-slope": ("pitch_offset_rad", 4.0 * DEG, 0.3 * DEG),
    }[effect.name]


HIDDEN = [n for n, e in EFFECTS.items() if e.expect]


@pytest.mark.parametrize("name", HIDDEN)
def test_the_hidden_effect_ranks_first_is_added_and_its_size_comes_out(sim_sets, name):
    effect = EFFECTS[name]
    ident = sim_sets.identified(name)
    out = ident.as_dict()
    assert out["candidates"][0]["family"] == effect.expect, [(c["family"], c["score"]) for c in out["candidates"][:3]]
    assert out["selected"] == [effect.expect]
    if name == "oil-temperature":  # the viscous friction found from the coldest to the hottest oil
        b0 = _param(ident, "lift_viscous_Ns_per_m")["value"]
        law = lambda T: 20000.0 * math.exp(-0.03 * (T - 40.0))  # noqa: E731  sim/params.py: viscous_N_s_per_m, per_degC
        for T in (10.0, 40.0, 70.0):  # within 10 % of the coldest oil's (the largest) viscous friction
            assert abs(Temperature.viscous_at(T, ident.model, b0, ident.after.beta["temperature"]) - law(T)) <= 0.1 * law(10.0), T
    else:
        pname, truth, tol = _truth(sim_sets, effect)
        p = _param(ident, pname)
        assert abs(p["value"] - truth) <= tol, (pname, p, truth)
        assert p["std"] < tol  # the data determine it
    # the test runs' payload: within the goal after, and never materially worse than before
    before, after = out["baseline"], out["after"]
    assert after["test_runs_scored"] == 4
    assert after["max_error_fs_pct"] <= GOAL_FS_PCT
    assert after["max_error_fs_pct"] <= before["max_error_fs_pct"] + 0.05
    # what is left is sensor noise: the null set's residual, and clearly below the declared model's
    floor = sim_sets.identified("null").after.rms_Nm
    assert after["residual_rms_Nm"] <= NOISE_FLOOR_FACTOR * floor
    assert before["residual_rms_Nm"] >= 1.05 * after["residual_rms_Nm"]


def test_an_effect_that_hurts_weighing_is_fixed_by_adding_it(sim_sets):
    """The effects that move the payload estimate by more than 0.3 % FS on the declared model
    are brought back to the null set's accuracy."""
    null_max = sim_sets.identified("null").as_dict()["after"]["max_error_fs_pct"]
    fixed = 0
    for name in ("seal-friction", "oil-temperature", "pressure-gain", "ground-slope"):
        out = sim_sets.identified(name).as_dict()
        assert out["baseline"]["max_error_fs_pct"] > 0.3, name
        assert out["after"]["max_error_fs_pct"] <= max(0.15, 2 * null_max), name
        fixed += 1
    assert fixed == 4


def test_the_null_set_adds_nothing(sim_sets):
    ident = sim_sets.identified("null")
    out = ident.as_dict()
    assert out["selected"] == []
    assert out["after"]["model"] == out["baseline"]["model"] == DEFAULT_MODEL
    assert out["after"]["residual_rms_Nm"] == out["baseline"]["residual_rms_Nm"]
    assert out["after"]["max_error_fs_pct"] <= 0.2
    top = out["candidates"][0]
    assert top["p_value"] >= 1e-3 and not top["selected"]
    # the residual of a complete model is close to white at the 1 s scale
    white = out["baseline"]["diagnostics"]["whiteness"]
    assert white["runs_not_white"] <= 2, white["runs"]


def test_a_complete_simpler_model_adds_nothing_either(sim_sets):
    """The null plant has no seal friction: the Coulomb + viscous model is complete for it, and
    offering the pressure-dependent friction must not add it."""
    from felfw.dataset import read_dataset
    from felfw.identify.pipeline import identify

    ident = identify(read_dataset(sim_sets.path("null")), sim_sets.terms, "friction-pressure_friction")
    out = ident.as_dict()
    assert "pressure_friction" in [c["family"] for c in out["candidates"]]
    assert out["selected"] == []
    assert out["baseline"]["max_error_fs_pct"] <= 0.2


def test_paper_c_finds_the_plants_own_friction(sim_sets):
    """Paper C (no friction) on the null plant, which has Coulomb and viscous friction: both are
    found and added, and the weighing comes back from ~4 % FS (lifts and lowerings fitted
    together without friction) to the null set's accuracy."""
    import json

    from felfw.dataset import read_dataset
    from felfw.identify.pipeline import identify

    ident = identify(read_dataset(sim_sets.path("null")), sim_sets.terms, "paper-c")
    out = ident.as_dict()
    json.dumps(out, allow_nan=False)  # every figure is a number (or null), never NaN or inf
    assert out["candidates"][0]["family"] == "coulomb_friction"
    assert {"coulomb_friction", "viscous_friction"} <= set(out["selected"])
    assert "pressure_friction" not in out["selected"]  # the null plant has no seal friction
    assert out["baseline"]["max_error_fs_pct"] > 2.0 and out["after"]["max_error_fs_pct"] <= 0.2
    coulomb = _param(ident, "lift_coulomb_N")
    assert abs(coulomb["value"] - 1000.0) <= 150.0  # sim/params.py: the lift cylinders' Coulomb force
