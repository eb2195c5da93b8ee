"""felfw identify --sil: on the nominal RL-80 with a +3 % gain error of the p1a transducer, the
firmware's own online estimate (payload.rls) weighs worse before than after the identified
model is deployed. End-to-end runs through the CLI (about 20 s each on the 2-core machine):
the friction method (Paper D) as the firmware's, and payload.rls's default (moment)."""

from __future__ import annotations

import json

import yaml

from tests.cli_inproc import run_felfw

# measured: 0.27 % FS before, 0.075 after (3.6x); a deployed model 3x worse than today's would
# leave less than a factor 2
MIN_IMPROVEMENT = 2.0


def test_sil_pressure_gain_lowers_the_online_error(tmp_path, capsys):
    out = tmp_path / "sil"
    code, stdout, err = run_felfw(capsys, "identify", "--sil", "--model", "friction", "-o", str(out), "--json")
    assert code == 0, err
    r = json.loads(stdout)
    assert r["effect"]["name"] == "pressure-gain"
    # the effect is named: the lift transducer's gain, near the simulated +3 %
    assert "pressure_gain" in r["model"]["selected"]
    gain = next(p for a in r["model"]["added"] if a["family"] == "pressure_gain" for p in a["parameters"]
                if p["name"] == "p1a_gain_error")
    assert abs(gain["value"] - 0.03) < 0.01
    before, after = r["before"], r["after"]
    assert before["trusted_lifts"] == after["trusted_lifts"] == 3
    assert {x["seed"] for x in before["per_run"]}.isdisjoint({x["seed"] for x in after["per_run"]})  # fresh lifts
    assert before["max_error_fs_pct"] > 0.15  # the hidden effect is visible to the firmware at all
    assert after["max_error_fs_pct"] * MIN_IMPROVEMENT < before["max_error_fs_pct"]
    assert after["rms_error_fs_pct"] * MIN_IMPROVEMENT < before["rms_error_fs_pct"]
    # what was deployed: the gain in the drivers' calibration layer (the after runs' drivers apply
    # it), payload.rls on the model file without it: the correction is applied once
    deploy = yaml.safe_load((out / "deploy.yaml").read_text())
    params = deploy["plugins"]["payload"]["params"]
    assert params["method"] == "identified" and params["calibration_file"] == r["files"]["deployed_model"]
    assert abs(deploy["calibration"]["p1a_gain"] - (1.0 - gain["value"])) < 1e-5
    deployed = yaml.safe_load(open(r["files"]["deployed_model"]).read())
    assert "pressure_gain" not in [e["family"] for e in deployed["effects"]] and "p1a_gain_error" not in deployed["sensor_corrections"]
    assert "pressure_gain" in [e["family"] for e in yaml.safe_load(open(r["files"]["model"]).read())["effects"]]
    assert json.loads((out / "sil.json").read_text())["after"] == after


def test_sil_with_the_default_method_deploys_a_model_the_firmware_trusts(tmp_path, capsys):
    """payload.rls's default (moment) on the same machine. Measured: before, no lift trusted (the
    gain error's run-to-run spread puts the std at 6.1-6.4 kg, over the 6 kg bound); after, three
    of three trusted, max error 0.109 % FS."""
    code, stdout, err = run_felfw(capsys, "identify", "--sil", "-o", str(tmp_path / "sil"), "--json")
    assert code == 0, err
    r = json.loads(stdout)
    assert r["before"]["model"].startswith("moment") and "moment+pressure_gain" in r["after"]["model"], r["after"]["model"]
    assert "pressure_gain" in r["model"]["selected"]
    after = r["after"]
    assert after["trusted_lifts"] == 3 and after["max_error_fs_pct"] < 0.25


def test_sil_bad_input_is_one_line(tmp_path, capsys):
    f = tmp_path / "a-file"
    f.write_text("x")
    for args, says in ((["-o", str(tmp_path / "x"), "--effects", "warp-drive"], "--effects warp-drive"),
                       (["-o", str(tmp_path / "x"), "--machine", "0", "--effects", "none"], "nothing is hidden"),
                       (["-o", str(tmp_path / "x"), str(tmp_path)], "--sil simulates"),
                       (["-o", str(tmp_path / "x"), "--model", "friction+payload_cog"], "--model friction+payload_cog: with --sil"),
                       (["-o", str(f)], "is a file")):
        code, stdout, err = run_felfw(capsys, "identify", "--sil", *args)
        assert code == 2, (args, err)
        assert says in err and len(err.strip().splitlines()) == 1, err
    assert f.read_text() == "x"


def test_calibration_layer_composes_the_models_angle_corrections_with_the_dealers():
    """A boom sensor reading truth x 1.01 + 1 deg after the dealer's calibration (gain 1.02,
    +0.5 deg): the model finds g = 0.01 then d = 1 deg / 1.01 (its order: gain, then offset) and
    the layer must map the raw reading back to the truth."""
    import math

    from felfw.identify.sil import calibration_layer

    g, d = 0.01, math.radians(1.0) / 1.01
    doc = {"effects": [{"family": "angle_gain"}, {"family": "angle_offset"}],
           "parameters": [{"name": "theta1_gain_error", "value": g}, {"name": "theta2_gain_error", "value": 0.0},
                          {"name": "theta1_offset_rad", "value": d}, {"name": "theta2_offset_rad", "value": 0.0}],
           "sensor_corrections": {"theta1_gain_error": g, "theta2_gain_error": 0.0, "theta1_offset_rad": d,
                                  "theta2_offset_rad": 0.0, "p1a_gain_error": 0.03}}
    dealer = {"theta1_gain": 1.02, "theta1_offset_deg": 0.5}
    layer, left = calibration_layer(doc, dealer)
    truth = math.radians(80.0)
    reading = truth * 1.01 + math.radians(1.0)  # what the model sees (after the dealer's calibration)
    raw = (reading - math.radians(0.5)) / 1.02  # what the driver reads
    theta = layer["theta1_gain"] * raw + math.radians(layer["theta1_offset_deg"])
    assert abs(math.degrees(theta - truth)) < 1e-3  # deg; rounding of the layer's keys
    assert left == {"p1a_gain_error": 0.03}  # the schema has no pressure gain: it stays in the model file
