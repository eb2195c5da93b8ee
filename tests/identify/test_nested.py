"""The nested check of the choice (felfw/identify/nested.py): the whole selection repeated
without each calibration run, and only what carries over to the run it did not see deployed.
On the second generator (tests/identify/analytic.py, not the simulator)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def identified(analytic_sets):
    return analytic_sets.identified


def test_terms_each_fold_chooses_differently_are_not_deployed(identified):
    """Loads placed differently each run: on all runs two dictionary terms pass every test (the
    issue's fleet failure: terms that pass in sample and weigh fresh lifts worse), but without
    one run each fold chooses other terms, and the choice mispredicts the run it did not see:
    nothing is deployed, the model is the baseline and says why."""
    ident = identified("payload-spread")
    out = ident.as_dict()
    n = out["nested"]
    assert out["found"] and out["selected"] == [] and out["deployed"] is False, (out["found"], out["selected"])
    assert "the deployed model is the baseline" in out["deployed_why"]
    assert all(2 * e["folds_chosen"] <= e["folds"] and not e["deployed"] for e in n["effects"]), n["effects"]
    o = n["overall"]
    assert not n["choice_holds"] and o["held_out_sse_selected_Nm2"] > 1.5 * o["held_out_sse_baseline_Nm2"], o
    assert o["weighing_rms_selected_kg"] > o["weighing_rms_baseline_kg"], o
    # the deployed model is the baseline: every run weighs as before
    assert all(r["estimate_after_kg"] == r["estimate_before_kg"] for r in out["runs"])
    assert [s for s in out["steps"] if s["stage"] == "nested"]  # the step that took them out
    doc = ident.model_document("payload-spread")  # what -o writes: the baseline, and why
    assert doc["effects"] == [] and doc["identified"]["deployed"] is False and doc["identified"]["found"] == out["found"]


@pytest.mark.parametrize("effect, formula", [("port-loss", "v1*|v1|*lever1"), ("stribeck", "sign(v1)*sqrt(|v1|)*lever1")])
def test_a_term_that_carries_over_is_chosen_in_most_folds_and_deployed(identified, effect, formula):
    out = identified(effect).as_dict()
    n = out["nested"]
    assert out["deployed"] is True and out["selected"] == [formula]
    e = n["effects"][0]
    assert e["effect"] == formula and e["deployed"] and 2 * e["folds_chosen"] > e["folds"], e
    # held out, the term explains most of what the baseline leaves, and the runs weigh better with it
    assert e["held_out_sse_with_Nm2"] < 0.5 * e["held_out_sse_without_Nm2"], e
    assert e["weighing_rms_with_kg"] < e["weighing_rms_without_kg"], e
    assert len(n["per_fold"]) == e["folds"] == out["calibration"]["runs"]
    # the deployed set, fitted without each run, beats the baseline on it: torque and weighing
    o = n["overall"]
    assert o["deployed_set"] == [formula] and o["deployed_set_torque_better"] and o["deployed_set_weighing_not_worse"], o
    assert o["weighing_rms_deployed_set_kg"] < 0.5 * o["weighing_rms_baseline_kg"], o


def test_nothing_found_means_no_nested_check(identified):
    out = identified("null").as_dict()
    assert out["found"] == [] and out["nested"] is None and out["deployed"] is False
    assert out["deployed_why"].startswith("nothing found")
