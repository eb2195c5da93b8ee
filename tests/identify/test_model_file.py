"""The found model as a calibration file: `felfw identify -o model.yaml` writes it, the pure
estimator (felfw.estimation.identified) evaluates it, `felfw payload estimate --calibration`
weighs with it exactly as identify's "after" says, and a file for another machine or with an
unknown family is refused with the file and the key."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from tests.cli_inproc import run_felfw as _felfw

from felfw.config import load_config
from felfw.dataset import write_dataset
from felfw.errors import DataError
from felfw.estimation.identified import IdentifiedModel
from felfw.estimation.identified_file import read_model
from felfw.estimation.offline import blinded_samples, calibrate_dataset, estimate_run
from felfw.estimation.online import OnlinePayloadEstimator, replay
from felfw.estimation.regressors import PayloadRegressors
from felfw.model import LoaderModel

from .analytic import analytic_dataset


@pytest.fixture(scope="module")
def machine():
    model = LoaderModel.from_config(load_config("RL-80", "bucket-200"))
    return model, PayloadRegressors(model)


@pytest.fixture(scope="module")
def identified_files(machine, tmp_path_factory):
    """Data sets of the second generator written to disk (a library family, a discovered term)
    and `felfw identify -o` of each."""
    model, _ = machine
    root = tmp_path_factory.mktemp("identify-model")
    out = {}
    for effect in ("pressure-gain", "port-loss"):
        ds = analytic_dataset(model, effect)
        write_dataset(root / effect, ds.loader, ds.implement, ds.runs)
        out[effect] = (root / effect, root / f"{effect}.yaml")
    return out


def _identify(capsys, dataset, output):
    code, out, err = _felfw(capsys, "identify", str(dataset), "-o", str(output), "--json")
    assert code == 0, err
    return json.loads(out)


@pytest.mark.parametrize("effect, added", [("pressure-gain", ["pressure_gain"]), ("port-loss", ["v1*|v1|*lever1"])])
def test_payload_estimate_with_the_model_weighs_as_identify_said(identified_files, capsys, effect, added):
    dataset, model_file = identified_files[effect]
    doc = _identify(capsys, dataset, model_file)
    assert doc["selected"] == added and doc["output"] == str(model_file)
    saved = yaml.safe_load(model_file.read_text())
    assert saved["machine"] == {"loader": "RL-80", "implement": "bucket-200", "full_scale_kg": 1200.0}
    assert saved["identified"]["verdict"] == doc["verdict"] == "explained"
    fams = [e["family"] for e in saved["effects"]]
    assert fams == (["discovered"] if effect == "port-loss" else ["pressure_gain"])
    if effect == "port-loss":
        assert saved["effects"][0]["name"] == "v1*|v1|*lever1" and saved["effects"][0]["factors"] == ["v1*|v1|", "lever1"]
    else:
        assert saved["sensor_corrections"].keys() == {"p1a_gain_error", "p1b_gain_error"}
    names = [p["name"] for p in saved["parameters"]]
    assert len(saved["covariance"]) == len(names) and all(p["std"] >= 0 for p in saved["parameters"])
    code, out, err = _felfw(capsys, "payload", "estimate", str(dataset), "--calibration", str(model_file), "--json")
    assert code == 0, err
    est = json.loads(out)
    assert est["method"] == "identified"
    after = {r["file"]: r["error_after_fs_pct"] for r in doc["runs"] if r["role"] == "test"}
    assert {r["file"]: r["error_fs_pct"] for r in est["runs"]} == after  # the same estimator, the same numbers
    assert max(after.values()) == doc["after"]["max_error_fs_pct"] <= 0.5


def test_nothing_added_weighs_as_the_payload_tool(machine):
    """With nothing added the identified model is the firmware's calibration, and the pure
    estimator gives the payload tool's estimate and standard deviation."""
    model, terms = machine
    ds = analytic_dataset(model, "null")
    cal = calibrate_dataset(ds, terms).methods["friction"]
    ident = IdentifiedModel.from_calibration(terms, ds.loader, ds.implement, cal)
    for run in ds.test_runs:
        samples = blinded_samples(run)
        a = estimate_run(run, terms, calibrate_dataset(ds, terms, only=("friction",)), "friction", samples=samples)
        b = estimate_run(run, terms, ident, "identified", samples=samples)
        assert b.estimate_kg == pytest.approx(a.estimate_kg, abs=1e-6) and b.std_kg == pytest.approx(a.std_kg, rel=1e-6)


def test_the_online_estimator_runs_the_identified_model(identified_files, machine, capsys):
    """What payload.rls will do with `method: identified`: load the file and hand the model to
    the online RLS unchanged (regression() and calibration are its interface)."""
    model, terms = machine
    dataset, model_file = identified_files["port-loss"]
    if not model_file.exists():
        _identify(capsys, dataset, model_file)
    found = read_model(model_file, terms, "RL-80", "bucket-200")
    ds = analytic_dataset(model, "port-loss")
    run = ds.test_runs[-1]
    est = OnlinePayloadEstimator(found, found.calibration, 1.0 / 50.0, terms.model.boom_range[0])
    tr = replay(est, run.blinded().data)
    valid = tr.valid & np.isfinite(tr.estimate_kg)
    assert valid.any()
    err = 100.0 * abs(float(tr.estimate_kg[valid][-1]) - run.payload_kg) / terms.full_scale_kg
    assert err <= 1.0, err


def test_the_estimator_imports_numpy_only():
    code = ("import sys; import felfw.estimation.identified, felfw.estimation.identified_terms; "
            "bad = [m for m in ('statsmodels', 'scipy', 'matplotlib', 'yaml') if m in sys.modules]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]", out


def _edited(src, tmp_path, edit) -> str:
    doc = yaml.safe_load(src.read_text())
    edit(doc)
    path = tmp_path / "edited.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


@pytest.mark.parametrize("case, edit, expect", [
    ("another machine", lambda d: d["machine"].update(loader="RL-60"),
     "machine: identified for RL-60 + bucket-200, this machine is RL-80 + bucket-200"),
    ("unknown family", lambda d: d["effects"][0].update(family="stiction"), "effects[0].family = 'stiction': unknown family"),
    ("unknown signal", lambda d: d["effects"][0].update(family="discovered", factors=["p9z"], parameters=["c"]),
     "effects[0].factors: unknown signal 'p9z'"),
    ("bad value", lambda d: d["parameters"][0].update(value="lots"), "parameters: malformed"),
    ("missing covariance", lambda d: d.pop("covariance"), "covariance: malformed"),
    ("not a model", lambda d: d.update(format="felfw/payload-calibration/v1"), "format: expected felfw/identified-model/v1"),
])
def test_a_wrong_model_file_is_refused_with_the_file_and_the_key(identified_files, machine, capsys, tmp_path, case, edit, expect):
    _, terms = machine
    dataset, model_file = identified_files["pressure-gain"]
    if not model_file.exists():
        _identify(capsys, dataset, model_file)
    path = _edited(model_file, tmp_path, edit)
    with pytest.raises(DataError) as exc:
        read_model(path, terms, "RL-80", "bucket-200")
    assert str(exc.value).startswith(f"{path}: ") and expect in str(exc.value), str(exc.value)
    if case in ("another machine", "unknown family"):  # the command a user runs: one line, exit 2
        code, out, err = _felfw(capsys, "payload", "estimate", str(dataset), "--calibration", path)
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and expect in err, err


def test_the_model_file_never_overwrites_an_input(identified_files, capsys, tmp_path):
    dataset, _ = identified_files["pressure-gain"]
    before = (dataset / "dataset.json").read_text()
    code, out, err = _felfw(capsys, "identify", str(dataset), "-o", str(dataset / "dataset.json"))
    assert code == 2 and "is an input of this command" in err and len(err.strip().splitlines()) == 1
    assert "--force" not in err  # identify has no --force: the error must not offer one
    assert (dataset / "dataset.json").read_text() == before
    code, out, err = _felfw(capsys, "identify", str(dataset), "-o", str(tmp_path / "m.yaml"), "--deploy", str(dataset / "dataset.json"))
    assert code == 2 and "--deploy" in err and "is an input of this command" in err and "--force" not in err
    assert (dataset / "dataset.json").read_text() == before and not any(tmp_path.iterdir())
    code, out, err = _felfw(capsys, "identify", str(dataset), "-o", str(tmp_path))
    assert code == 2 and "is a folder" in err and len(err.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())


def test_sensor_corrections_applied_upstream_give_the_same_weighing(identified_files, machine, capsys):
    """Designed for the drivers' config layer: data corrected upstream, weighed by the model
    without its sensor corrections, give what the raw data give with them."""
    from dataclasses import replace

    model, terms = machine
    dataset, model_file = identified_files["pressure-gain"]
    if not model_file.exists():
        _identify(capsys, dataset, model_file)
    found = read_model(model_file, terms, "RL-80", "bucket-200")
    gains = found.sensor_corrections()
    run = analytic_dataset(model, "pressure-gain").test_runs[0]
    raw = estimate_run(run, terms, found, "identified")
    # each gain as the model holds it: the chamber's pressure is read (1 + g) too large
    data = dict(run.data, p1a=run.data["p1a"] / (1.0 + gains["p1a_gain_error"]), p1b=run.data["p1b"] / (1.0 + gains["p1b_gain_error"]))
    fixed = estimate_run(replace(run, data=data), terms, found.without_sensor_corrections(), "identified")
    assert math.isclose(fixed.estimate_kg, raw.estimate_kg, rel_tol=0.0, abs_tol=0.002 * terms.full_scale_kg), (fixed, raw, gains)


def test_a_calibration_with_a_saturated_chambers_offset_is_the_model_it_was_made_with():
    """A payload calibration may keep a saturated chamber's transducer offset (p1b_offset_Pa,
    felfw.estimation.quasi_static.calibrate); as an identified model with nothing added (the
    baseline identify --sil deploys when nothing passes) it has that column and weighs as the
    calibration's own model: y, X, r equal where p1b reads at the floor and where it reads."""
    from felfw.estimation.quasi_static import LiftCalibration, QuasiStaticModel, MotionSamples

    terms = PayloadRegressors.from_config(load_config("RL-60", "bucket-200"))
    floor = 2.0e5  # Pa: the transducers' range bottom
    terms.pressure_floor_Pa = floor
    qs = QuasiStaticModel(terms, "moment", floor_offsets=("p1b",))
    names = qs.column_names([1, -1])
    assert "p1b_offset_Pa" in names
    rng = np.random.default_rng(3)
    theta = rng.normal(0.0, 1.0, len(names))
    cal = LiftCalibration("moment", names, theta, np.eye(len(names)) * 1e-4, [1, -1], 300.0, 1000, stribeck=qs.stribeck)
    model = IdentifiedModel.from_calibration(terms, "RL-60", "bucket-200", cal)
    n = 80
    s = MotionSamples(np.linspace(0.8, 2.0, n), np.full(n, 0.3), np.full(n, 120e5), np.where(np.arange(n) < 40, floor, 8e5),
                      np.full(n, 40e5), np.full(n, 20e5), np.full(n, 0.1), np.zeros(n), np.zeros(n), np.zeros(n),
                      np.zeros(n), np.zeros(n), np.full(n, 40.0), 0.01)
    own = QuasiStaticModel.for_calibration(terms, cal).regression(s, cal.directions)
    mine = model.regression(s)
    for a, b in zip(own, mine):
        assert np.allclose(a, b, rtol=1e-12, atol=1e-9)
    sat_col = mine[1][:, names.index("p1b_offset_Pa")]
    assert np.all(sat_col[:20] != 0.0) and np.all(sat_col[45:] == 0.0)  # the column lives where p1b is saturated


def test_deploy_writes_the_machine_layer_the_drivers_apply(identified_files, machine, capsys, tmp_path):
    """`felfw identify -o M --deploy L`: L is a machine config layer (payload.rls runs M, the
    drivers apply the sensor corrections); M leaves those to the drivers, so data corrected by
    the layer and weighed by M give what the whole model gives on the raw data."""
    model, terms = machine
    dataset, _ = identified_files["pressure-gain"]
    deployed, layer_file = tmp_path / "deployed.yaml", tmp_path / "layer.yaml"
    code, out, err = _felfw(capsys, "identify", str(dataset), "-o", str(deployed), "--deploy", str(layer_file), "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["deployed"] and report["deploy"]["file"] == str(layer_file)
    cfg = load_config(loader="RL-80", implement="bucket-200", files=[str(layer_file)])
    assert cfg.plugins["payload"].params == {"method": "identified", "calibration_file": str(deployed.resolve())}
    # the generator's p1a reads 2.5 % high: the layer's gain is the inverse within 2 of the fit's std
    model_file = identified_files["pressure-gain"][1]
    if not model_file.exists():
        _identify(capsys, dataset, model_file)
    full = read_model(model_file, terms, "RL-80", "bucket-200")
    std = next(p["std"] for p in yaml.safe_load(model_file.read_text())["parameters"] if p["name"] == "p1a_gain_error")
    assert abs(cfg.calibration.p1a_gain - 1 / 1.025) < 2 * std
    doc = yaml.safe_load(deployed.read_text())
    assert "pressure_gain" not in [e["family"] for e in doc["effects"]]
    assert doc["applied_by_the_drivers"]["families"] == ["pressure_gain"]
    from dataclasses import replace

    run = analytic_dataset(model, "pressure-gain").test_runs[0]
    raw = estimate_run(run, terms, full, "identified")
    cal = cfg.calibration
    data = dict(run.data, p1a=run.data["p1a"] * cal.p1a_gain + cal.p1a_offset_bar * 1e5,
                p1b=run.data["p1b"] * cal.p1b_gain + cal.p1b_offset_bar * 1e5)
    fixed = estimate_run(replace(run, data=data), terms, read_model(deployed, terms, "RL-80", "bucket-200"), "identified")
    assert math.isclose(fixed.estimate_kg, raw.estimate_kg, rel_tol=0.0, abs_tol=0.002 * terms.full_scale_kg), (fixed, raw)


def test_deploy_needs_the_model_file(identified_files, capsys, tmp_path):
    dataset, _ = identified_files["pressure-gain"]
    code, out, err = _felfw(capsys, "identify", str(dataset), "--deploy", str(tmp_path / "layer.yaml"))
    assert code == 2 and "--deploy needs -o" in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
