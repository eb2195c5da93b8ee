"""identify takes a run's samples as `felfw payload` does: without those within the relief margin
of the relief setting (felfw.estimation.offline.run_samples), so its 'before' weighs what the
payload tool weighs. At the nominal setting no sample of these sets is near relief; at 40 bar
three lifts are, and both tools leave the same runs out."""

from __future__ import annotations

import json

import numpy as np

from felfw.dataset import read_dataset
from felfw.estimation.offline import calibrate_dataset
from felfw.estimation.regressors import PayloadRegressors
from felfw.identify.diagnostics import conditional_means
from felfw.identify.pipeline import identify

LOW_RELIEF_PA = 40e5  # below the loaded lifts' pressures: their steady motion is all near relief


def test_identify_leaves_out_the_samples_near_relief_that_the_payload_tool_does(sim_sets):
    ds = read_dataset(sim_sets.path("null"))
    nominal = sim_sets.terms
    low = PayloadRegressors(nominal.model, LOW_RELIEF_PA, nominal.pressure_floor_Pa, nominal.pressure_noise_Pa)
    for terms, runs in ((nominal, 8), (low, 5)):
        payload_tool = calibrate_dataset(ds, terms).runs
        ident = identify(ds, terms, nest=False, discover=False)
        assert len(payload_tool) == runs
        assert sorted(p.file for p in ident.calibration) == sorted(payload_tool), terms.relief_pressure_Pa
    json.dumps(ident.as_dict(), allow_nan=False, default=str)  # what --json writes


def test_a_bin_of_one_window_has_no_standard_error_and_stays_json():
    """A direction left with one window (as near relief) has no standard error: None in the
    report, not NaN, which `felfw identify --json` cannot write (it failed with an internal error)."""
    one = conditional_means(np.array([3.0]), np.array([0]), np.array([1]), {})["direction"][0]
    assert one == {"bin": "lifting", "mean_Nm": 3.0, "se_Nm": None, "windows": 1, "runs": 1}
    json.dumps(one, allow_nan=False)
