"""Issue 8 acceptance for flow limitation, on the simulator with the standard firmware
(flow_limit -> u1, esl -> u2, watchdog): 800 rpm fast lowering with a full bucket, the rpm step
mid-lowering, no interference when the pump is big enough, and `felfw run --json`."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from felfw.runtime import run_stepped

from .helpers import firmware, run_recorded


@pytest.fixture(scope="module")
def low_rpm_full():
    """lower-low-rpm (800 rpm, lever -1 from 1.5 s to 10 s) with a full bucket, with and without."""
    return {m: run_stepped(firmware("lower-low-rpm", payload="full", flow={"mitigation": m}), 12.0) for m in (False, True)}


def test_800_rpm_full_bucket_without_mitigation_the_esl_error_exceeds_2_deg(low_rpm_full):
    report = low_rpm_full[False].report
    assert report["esl"]["steady_error_deg"]["lowering"] > 2.0
    fl = report["flow_limit"]
    assert fl["mitigation"] is False and fl["saturation_level"] is None and fl["limited_s"] == 0.0
    assert fl["flow_short_s"] > 5.0  # it still measures the shortage: r_difference ~1 all along
    assert fl["max_r_difference"] > 0.9


def test_800_rpm_full_bucket_with_mitigation_the_esl_error_is_within_1_deg(low_rpm_full):
    report = low_rpm_full[True].report
    assert report["esl"]["steady_error_deg"]["lowering"] <= 1.0
    sat = report["flow_limit"]["saturation_level"]
    # the lowering command found: beyond the lift's dead-zone edge (-0.27), well short of full
    assert -0.8 < sat < -0.3
    # the level was set once: by the pump-flow estimate (rpm on the bus) or found by the ratio test
    assert report["flow_limit"]["finds"] + report["flow_limit"]["predictions"] >= 1 and report["faults"] == []


def test_rpm_step_to_2000_mid_lowering_releases_the_limit_within_1_s():
    rec = run_recorded(firmware("rpm-step"), 14.0, ["u1", "joy_boom", "rpm", "gamma_true", "gamma_ref"])
    t, u1, lever, rpm = rec.t, rec["u1"], rec["joy_boom"], rec["rpm"]
    limited = np.abs(u1) < np.abs(lever) - 1e-9
    assert limited[(t > 3.0) & (t < 6.0)].all()  # 800 rpm: limited
    seen = t[np.flatnonzero(rpm >= 2000.0)[0]]  # the firmware's first 2000 rpm sample
    motion = (t >= seen) & (t < 12.0)  # the lever stays at -0.8 until 12 s
    last = t[motion][limited[motion]]
    assert last.size and last.max() + 0.01 - seen <= 1.0
    assert not limited[(t > last.max()) & (t < 12.0)].any()  # released for good: no oscillation
    report = rec.result.report
    assert report["flow_limit"]["releases"] == 1
    assert report["esl"]["steady_error_deg"]["lowering"] <= 1.0


@pytest.mark.parametrize("scenario,payload", [("lower-fast", "empty"), ("lower-medium", "full"), ("lift-fast", "full")])
def test_enough_flow_at_2000_rpm_leaves_the_lever_alone(scenario, payload):
    """The pump's shortage never limits; the follow cap (the tilt valve's capacity with the
    margin a full bucket's lowering gets) is the only other limit, and only on that lowering."""
    rec = run_recorded(firmware(scenario, payload=payload), 10.0, ["u1", "joy_boom", "flow_limited", "follow_capped"])
    lever = np.clip(rec["joy_boom"], -1, 1)
    assert not rec["flow_limited"].any() and rec.result.report["flow_limit"]["saturation_level"] is None
    capped = rec["follow_capped"] > 0.5
    assert np.array_equal(rec["u1"][~capped], lever[~capped])
    if (scenario, payload) != ("lower-medium", "full"):
        assert not capped.any()
    else:  # RL-80's -0.65 lever with a full bucket: the cap holds it, at a bounded cost
        assert capped.any() and (np.abs(rec["u1"][capped]) > 0.7 * np.abs(lever[capped])).all()


def _felfw_run(tmp_path, *extra):
    layer = tmp_path / "full.yaml"
    layer.write_text(yaml.safe_dump({"plugins": {"plant": {"params": {"payload": "full"}}}}))
    out = subprocess.run([sys.executable, "-m", "felfw.cli.main", "run", "--sim", "--scenario", "lower-low-rpm",
                          "--duration", "12", "--json", "-c", str(layer), *extra],
                         capture_output=True, text=True, timeout=120, check=True)
    return json.loads(out.stdout)


def test_felfw_run_json_reports_faults_and_the_saturation_level(tmp_path):
    on = _felfw_run(tmp_path)
    assert isinstance(on["faults"], list)
    assert -0.8 < on["flow_limit"]["saturation_level"] < -0.3
    assert on["esl"]["steady_error_deg"]["lowering"] <= 1.0
    off = _felfw_run(tmp_path, "--no-mitigation")
    assert off["flow_limit"]["mitigation"] is False and off["flow_limit"]["saturation_level"] is None
    assert off["esl"]["steady_error_deg"]["lowering"] > 2.0
