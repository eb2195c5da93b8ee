"""Identified sensor errors as the drivers' calibration layer (felfw.identify.sil.calibration_layer,
felfw.drivers.calibration), end to end on the simulator: a hidden p1a gain error, p1a zero error
or pressure delay (sim.sensors, the scenario's `sensors:` key) is identified on the session's
data sets (tests/identify/sim_sets.py), written into the layer, applied by the simulated drivers
on a fresh run of the same machine, and the corrected readings are the plant's truth again within
the fit's standard deviation. The deployed model file then no longer holds those corrections."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from felfw.config import load_config
from felfw.identify.sil import calibration_layer, deployed_model
from sim.scenario import SCENARIO_DIR
from sim.session import TRUTH_INDEX, SimSession

from .sim_sets import EFFECTS

# a correct estimate is within this many of its standard deviations (a 1-sigma bound fails a
# right answer one time in three); each case also asserts the hidden error itself is 10x larger
SIGMAS = 2.0


def _param(doc: dict, name: str) -> tuple[float, float]:
    p = next(p for p in doc["parameters"] if p["name"] == name)
    return float(p["value"]), float(p["std"])


def _run(tmp_path, sensors: dict, calibration: dict | None, ticks: int = 600):
    """A lift on the machine with the hidden sensor errors, its drivers applying calibration:
    (readings, truth) by name, arrays over the ticks (NaN where a sensor sent nothing)."""
    doc = yaml.safe_load((SCENARIO_DIR / "lift-medium.yaml").read_text())
    doc["sensors"] = sensors
    path = tmp_path / "lift-medium.yaml"
    path.write_text(yaml.safe_dump(doc))
    s = SimSession(load_config("RL-80", "bucket-200"), str(path), seed=11, calibration=calibration, payload=600.0)
    s.start()
    reads, truth, boom = [], [], 0.0
    for k in range(ticks):
        if k:
            s.tick(k, boom, 0.0)  # the driver's boom joystick straight to the valve (core.manual)
        boom = s.joystick.get("joy_boom", boom)
        reads.append([math.nan if v is None else v for v in s.reading_values])
        truth.append(list(s.truth_values))
    names = s.sensor_set.names
    r, t = np.array(reads), np.array(truth)
    return {n: r[:, i] for i, n in enumerate(names)}, {n: t[:, TRUTH_INDEX[n]] for n in names if n in TRUTH_INDEX}


def _identified(sim_sets, name: str) -> dict:
    return sim_sets.identified(name).model_document("sim_sets")


def test_a_p1a_gain_error_identified_and_applied_by_the_drivers_reads_true(sim_sets, tmp_path):
    doc = _identified(sim_sets, "pressure-gain")
    layer, left = calibration_layer(doc)
    b, sd = _param(doc, "p1a_gain_error")
    assert set(layer) == {"p1a_gain", "p1a_offset_bar"} and "p1a_gain_error" not in left
    assert layer["p1a_gain"] == pytest.approx(1.0 - b, abs=1e-6)
    sensors = EFFECTS["pressure-gain"].sensors  # p1a reads truth x 1.03
    raw, truth = _run(tmp_path, sensors, None)
    fixed, _ = _run(tmp_path, sensors, layer)
    loaded = truth["p1a"] > 50e5  # well above the noise and the resolution
    ratio_raw = float(np.median(raw["p1a"][loaded] / truth["p1a"][loaded])) - 1.0
    ratio = float(np.median(fixed["p1a"][loaded] / truth["p1a"][loaded])) - 1.0
    assert ratio_raw == pytest.approx(0.03, abs=0.002)  # the hidden error is there
    # the corrected reading's relative error against the fit's std of the correction (1.03 x sd of b)
    assert abs(ratio) <= SIGMAS * 1.03 * sd, (ratio, sd)
    assert abs(ratio) * 10 < ratio_raw


def test_a_p1a_zero_error_identified_and_applied_by_the_drivers_reads_true(sim_sets, tmp_path):
    doc = _identified(sim_sets, "pressure-offset")
    layer, _ = calibration_layer(doc)
    bias, sd = _param(doc, "lift_force_bias_N")
    from felfw.estimation.regressors import PayloadRegressors

    area = PayloadRegressors.from_config(load_config("RL-80", "bucket-200")).lift.area_a
    assert set(layer) == {"p1a_gain", "p1a_offset_bar"} and layer["p1a_gain"] == 1.0
    sensors = EFFECTS["pressure-offset"].sensors  # p1a reads truth + 5 bar
    raw, truth = _run(tmp_path, sensors, None)
    fixed, _ = _run(tmp_path, sensors, layer)
    off_raw = float(np.nanmean(raw["p1a"] - truth["p1a"])) / 1e5
    off = float(np.nanmean(fixed["p1a"] - truth["p1a"])) / 1e5
    assert off_raw == pytest.approx(5.0, abs=0.1)
    assert abs(off) <= SIGMAS * sd / area / 1e5, (off, sd / area / 1e5)  # bar
    assert abs(off) * 10 < off_raw


def _lag_ticks(reading: np.ndarray, truth: np.ndarray, most: int = 15) -> int:
    """The delay (ticks) at which a channel's readings match its truth best."""
    ok = np.isfinite(reading)
    err = [np.mean((reading[most:][ok[most:]] - truth[most - L:len(truth) - L][ok[most:]]) ** 2) for L in range(most)]
    return int(np.argmin(err))


def test_a_pressure_delay_identified_becomes_an_angle_delay_that_aligns_the_channels(sim_sets, tmp_path):
    doc = _identified(sim_sets, "time-delay")
    layer, left = calibration_layer(doc)
    lag, sd = _param(doc, "pressure_lag_s")
    # the pressures report late; they cannot be advanced: the angles are held back to match them
    assert set(layer) == {"theta1_delay_s", "theta2_delay_s"} and layer["theta1_delay_s"] == pytest.approx(lag, abs=1e-4)
    sensors = EFFECTS["time-delay"].sensors  # p1a, p1b 50 ms late
    dt = 0.01
    raw, truth = _run(tmp_path, sensors, None)
    fixed, _ = _run(tmp_path, sensors, layer)
    before = (_lag_ticks(raw["p1a"], truth["p1a"]) - _lag_ticks(raw["theta1"], truth["theta1"])) * dt
    after = (_lag_ticks(fixed["p1a"], truth["p1a"]) - _lag_ticks(fixed["theta1"], truth["theta1"])) * dt
    assert before == pytest.approx(0.05, abs=1e-9)
    # what is left between the channels: the fit's error and the driver's whole ticks
    assert abs(after) <= SIGMAS * sd + dt / 2, (after, lag, sd)
    assert abs(after) < before


def test_the_deployed_model_leaves_the_layers_corrections_to_the_drivers(sim_sets):
    """Each correction once: the deployed model file has no family the layer holds, its
    parameters and covariance shrink to match, and payload.rls can run it (a delay included)."""
    from felfw.estimation.identified import IdentifiedModel
    from felfw.estimation.regressors import PayloadRegressors

    terms = PayloadRegressors.from_config(load_config("RL-80", "bucket-200"))
    for name, family in (("pressure-gain", "pressure_gain"), ("time-delay", "time_delay")):
        doc = _identified(sim_sets, name)
        layer, _ = calibration_layer(doc)
        dep = deployed_model(doc, layer)
        assert family in [e["family"] for e in doc["effects"]]
        assert family not in [e["family"] for e in dep["effects"]] and dep["applied_by_the_drivers"]["families"] == [family]
        model = IdentifiedModel.from_dict(dep, name, terms, "RL-80", "bucket-200")
        assert len(model.names) == len(dep["covariance"]) == len(doc["parameters"]) - len(
            next(e for e in doc["effects"] if e["family"] == family)["parameters"])
        assert model.sensor_corrections() == {} and not model.corrections()
        full = IdentifiedModel.from_dict(doc, name, terms, "RL-80", "bucket-200")
        shared = [n for n in model.names]
        assert np.array_equal(model.values, np.array([full.parameter(n) for n in shared]))


def test_the_layer_composes_the_models_pressure_corrections_with_the_dealers():
    """A p1a transducer reading truth x 1.03 + 5 bar after the dealer's calibration (gain 1.01,
    +0.5 bar): the model's torque columns add, p = (1 - b) reading - F0 / A1a, so b = 0.03 / 1.03
    and F0 = A1a x 5 bar / 1.03; the layer must map the raw reading back to the truth."""
    from felfw.estimation.regressors import PayloadRegressors

    area = PayloadRegressors.from_config(load_config("RL-80", "bucket-200")).lift.area_a
    b = 0.03 / 1.03
    f0 = (1.0 - b) * 5e5 * area  # (1 - b)(1.03 p + 5 bar) - F0 / A = p
    doc = {"machine": {"loader": "RL-80", "implement": "bucket-200"},
           "effects": [{"family": "pressure_gain", "parameters": ["p1a_gain_error", "p1b_gain_error"]},
                       {"family": "pressure_offset", "parameters": ["lift_force_bias_N"]}],
           "parameters": [{"name": "p1a_gain_error", "value": b}, {"name": "p1b_gain_error", "value": 0.0},
                          {"name": "lift_force_bias_N", "value": f0}],
           "sensor_corrections": {"p1a_gain_error": b, "p1b_gain_error": 0.0}}
    dealer = {"p1a_gain": 1.01, "p1a_offset_bar": 0.5}
    layer, left = calibration_layer(doc, dealer)
    assert set(layer) == {"p1a_gain", "p1a_offset_bar"} and left == {}  # p1b held at zero: left as the dealer left it
    for truth in (20e5, 150e5):
        reading = truth * 1.03 + 5e5  # what the model sees
        raw = (reading - 0.5e5) / 1.01  # what the driver reads
        assert abs(layer["p1a_gain"] * raw + layer["p1a_offset_bar"] * 1e5 - truth) < 0.01e5  # bar; the keys' rounding
