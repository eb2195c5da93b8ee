"""Sensor calibration (eq. 6.1) on simulated sweeps with known offsets, gains and biases."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from felfw.cli.main import main
from felfw.config import load_config
from felfw.dataset import write_run_csv
from felfw.errors import DataError
from felfw.estimation.sensor_calibration import calibrate_joint
from felfw.model import LoaderModel

DEG = math.pi / 180


@pytest.fixture(scope="module")
def model():
    return LoaderModel.from_config(load_config("RL-80", "bucket-200"))


def sweep(model, seed=0, duration_s=60.0, rate_hz=100.0, truth=None, fraction=1.0):
    """A manual sweep of both joints over their range, read through sensors with the noise and
    resolution of base.yaml (angles 0.03 deg noise, 0.01 deg steps; extensions 0.5 mm steps),
    mounted with the given offsets and extension sensors with the given gain and bias."""
    truth = truth or {"theta1": (-3.7 * DEG, 1.08, -0.012), "theta2": (126.7 * DEG, 0.93, 0.021)}
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    cols = {"t": t}
    for joint, cyl, period in (("theta1", model.lift, 23.0), ("theta2", model.tilt, 17.0)):
        lo, hi = cyl.angle_min, cyl.angle_max
        mid, half = (lo + hi) / 2, (hi - lo) / 2 * fraction
        theta = mid - half * np.cos(2 * np.pi * t / period)  # the operator runs the joint end to end
        off, gain, bias = truth[joint]
        raw = theta - off + rng.normal(0.0, 0.03 * DEG, t.size)
        cols[joint] = np.round(raw / (0.01 * DEG)) * (0.01 * DEG)
        x_raw = (cyl.position(theta) - bias) / gain
        cols["x" + joint[-1]] = np.round(x_raw / 0.0005) * 0.0005
    for p in ("p1a", "p1b", "p2a", "p2b"):
        cols[p] = np.full(t.size, 50e5)
    return cols, truth


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_known_offsets_gains_and_biases_are_recovered(model, seed):
    cols, truth = sweep(model, seed)
    for joint, cyl in (("theta1", model.lift), ("theta2", model.tilt)):
        off, gain, bias = truth[joint]
        r = calibrate_joint(cyl, joint, cols[joint], cols["x" + joint[-1]])
        assert abs(r.offset_deg - off / DEG) < 0.05, f"{joint}: offset {r.offset_deg:.4f} vs {off / DEG:.4f} deg"
        assert abs(r.bias_m - bias) < 0.5e-3
        assert abs(r.gain - gain) < 1e-3
        # the calibrated extension sensor agrees with the true cylinder position over the stroke
        x_raw_ends = (cyl.position(np.array([cyl.angle_min, cyl.angle_max])) - bias) / gain
        x_cal = r.gain * x_raw_ends + r.bias_m
        assert np.max(np.abs(x_cal - cyl.position(np.array([cyl.angle_min, cyl.angle_max])))) < 0.5e-3
        assert r.max_error_m < 3e-3  # residual = angle noise through the lever + quantisation
        assert r.offset_std_rad / DEG < 0.02  # the reported uncertainty is honest and small


def test_offset_uncertainty_matches_the_actual_scatter(model):
    """Over 12 sweeps the spread of the offset estimates is what offset_std predicts (within x2)."""
    errs, stds = [], []
    for seed in range(12):
        cols, truth = sweep(model, seed, duration_s=20.0)
        r = calibrate_joint(model.lift, "theta1", cols["theta1"], cols["x1"])
        errs.append(r.offset_deg - truth["theta1"][0] / DEG)
        stds.append(math.degrees(r.offset_std_rad))
    spread = float(np.std(errs))
    assert 0.5 < spread / float(np.mean(stds)) < 2.0


def test_a_short_sweep_is_refused_with_a_clear_error(model):
    cols, _ = sweep(model, fraction=0.3)
    with pytest.raises(DataError, match="covers .* deg of the .* joint range"):
        calibrate_joint(model.tilt, "theta2", cols["theta2"], cols["x2"])


def test_a_dead_extension_sensor_is_refused(model):
    cols, _ = sweep(model)
    with pytest.raises(DataError, match="never changes"):
        calibrate_joint(model.lift, "theta1", cols["theta1"], np.zeros_like(cols["x1"]))


def run_cli(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    out = capsys.readouterr()
    return e.value.code, out.out, out.err


def test_cli_reports_and_writes_the_machine_calibration_layer(model, tmp_path, capsys):
    cols, truth = sweep(model, seed=5)
    log = write_run_csv(tmp_path / "sweep.csv", cols)
    layer = tmp_path / "machine.yaml"
    layer.write_text("machine:\n  name: rl80-test\n")
    code, out, err = run_cli(["calibrate", "sensors", str(log), "--machine-config", str(layer), "--json"], capsys)
    assert code == 0, err
    rep = json.loads(out)
    assert rep["written"] and rep["machine"] == "rl80-test"
    for joint in ("theta1", "theta2"):
        assert abs(rep["joints"][joint]["offset_deg"] - truth[joint][0] / DEG) < 0.05
        assert abs(rep["joints"][joint]["bias_m"] - truth[joint][2]) < 0.5e-3
        assert rep["joints"][joint]["max_extension_error_m"] < 3e-3
    doc = yaml.safe_load(layer.read_text())
    assert doc["machine"]["name"] == "rl80-test"  # the rest of the layer is kept
    assert abs(doc["calibration"]["theta2_offset_deg"] - 126.7) < 0.05
    # the written layer is a valid config layer with exactly base.yaml's calibration keys
    cfg = load_config("RL-80", "bucket-200", files=[str(layer)])
    assert abs(cfg.calibration.x1_gain - 1.08) < 1e-3
    # calibrating again on the same log, now read as taken with that calibration applied,
    # is a fixed point only if the log is re-recorded calibrated: apply it and expect ~zero change
    cal = cfg.calibration
    cols2 = dict(cols)
    cols2["theta1"] = cols["theta1"] + math.radians(cal.theta1_offset_deg)
    cols2["theta2"] = cols["theta2"] + math.radians(cal.theta2_offset_deg)
    cols2["x1"] = cal.x1_gain * cols["x1"] + cal.x1_offset_m
    cols2["x2"] = cal.x2_gain * cols["x2"] + cal.x2_offset_m
    log2 = write_run_csv(tmp_path / "sweep-calibrated.csv", cols2)
    code, out, err = run_cli(["calibrate", "sensors", str(log2), "--machine-config", str(layer), "--json",
                              "--dry-run"], capsys)
    assert code == 0, err
    rep2 = json.loads(out)
    assert abs(rep2["calibration"]["theta2_offset_deg"] - cal.theta2_offset_deg) < 1e-3
    assert abs(rep2["calibration"]["x1_offset_m"] - cal.x1_offset_m) < 1e-5


def test_cli_names_a_missing_extension_column(model, tmp_path, capsys):
    cols, _ = sweep(model)
    del cols["x2"]
    log = write_run_csv(tmp_path / "no-x2.csv", cols)
    code, out, err = run_cli(["calibrate", "sensors", str(log), "--machine-config", str(tmp_path / "m.yaml"),
                              "--joint", "theta2"], capsys)
    assert code == 2 and "no column x2" in err and "Traceback" not in err
    assert not (tmp_path / "m.yaml").exists()
