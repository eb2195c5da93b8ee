"""With the engine speed on the bus the limiter sets the boom level from the pump flow before the
tilt starves (the config's pump and valve figures, eq. 4.4); without it, the ratio test alone."""

import numpy as np
import pytest

from felfw.control.esl_metrics import STEADY_SETTLE_S, cell_metrics
from felfw.runtime import run_stepped

from .helpers import firmware

RECORD = ["gamma_true", "gamma_ref", "u2", "joy_boom", "esl_enable", "theta1_dot_true"]


def metrics(predict: bool):
    r = run_stepped(firmware("lower-low-rpm", payload="full", flow={"predict": predict}), 12.0, record=RECORD)
    tr = r.trace
    engaged = np.isfinite(tr["gamma_ref"]) & (tr["esl_enable"] > 0.5)
    m = cell_metrics(r.t, tr["gamma_true"] - tr["gamma_ref"], tr["u2"], tr["joy_boom"], engaged,
                     settle_s=STEADY_SETTLE_S, boom_rate=tr["theta1_dot_true"])
    return m, r.report["flow_limit"]


@pytest.fixture(scope="module")
def both():
    return {p: metrics(p) for p in (False, True)}


def test_the_pump_flow_estimate_sets_the_level_before_the_tilt_starves(both):
    m, fl = both[True]
    assert fl["predictions"] >= 1 and -0.8 < fl["saturation_level"] < -0.3
    assert m["steady_error_deg"] <= 1.0
    # the bucket no longer dips while the shortage is being detected (measured 1.4 deg against 7.6)
    assert m["peak_error_deg"] <= 2.0


def test_the_ratio_test_alone_still_finds_the_level(both):
    m, fl = both[False]
    assert fl["predictions"] == 0 and fl["finds"] >= 1
    assert m["steady_error_deg"] <= 1.0
    assert m["peak_error_deg"] > both[True][0]["peak_error_deg"] + 2.0
