"""Trace comparison for split runs: bit identity or the exact place and size of a divergence."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import yaml

from tests.deploy.conftest import deploy_module, free_port

compare = deploy_module("sil/compare.py")


def traces(n=200):
    t = np.arange(n) * 0.01
    theta1 = 0.6 + 0.2 * np.sin(2 * np.pi * 0.5 * t)  # rad
    p1a = np.where(t < 1.0, np.nan, 8e6 + 1e5 * t)  # Pa, invalid for the first second
    return {"t": t, "theta1": theta1, "p1a": p1a}


def test_identical_runs_are_identical_and_a_one_ulp_change_is_found():
    ref = traces()
    assert compare.compare_traces(ref, {k: v.copy() for k, v in ref.items()})["identical"] is True
    split = {k: v.copy() for k, v in ref.items()}
    split["theta1"][137] = np.nextafter(split["theta1"][137], np.inf)  # one ulp of ~0.6 rad: 1.1e-16 rad
    result = compare.compare_traces(ref, split)
    assert result["identical"] is False
    assert result["mismatched"]["theta1"]["first_tick"] == 137
    assert 0 < result["mismatched"]["theta1"]["max_abs_diff"] <= 2.3e-16


def test_a_lost_sample_a_shorter_run_and_a_missing_signal_are_each_reported():
    ref = traces()
    split = {k: v.copy() for k, v in ref.items()}
    split["p1a"][150] = np.nan  # a sample the split run never got
    assert compare.compare_traces(ref, split)["mismatched"]["p1a"] == {
        "first_tick": 150, "max_abs_diff": 0.0, "nan_mismatches": 1, "ticks": [200, 200]}
    short = {k: v[:180].copy() for k, v in ref.items()}
    result = compare.compare_traces(ref, short)
    assert result["identical"] is False and result["mismatched"]["theta1"]["first_tick"] == 180
    del split["p1a"]
    result = compare.compare_traces(ref, split)
    assert result["only_in_reference"] == ["p1a"] and result["identical"] is True  # shared signals equal
    assert compare.compare_traces(ref, {"t": ref["t"]})["identical"] is False  # nothing shared: no verdict


def test_firmware_trace_command_round_trips_through_the_bus(tmp_path):
    layer = tmp_path / "layer.yaml"
    layer.write_text(yaml.safe_dump({
        "machine": {"name": "trace"}, "bus": {"listen": [f"tcp/127.0.0.1:{free_port()}"]},
        "plugins": {"joy_boom": {"type": "core.constant",
                                 "params": {"signal": "joy_boom", "value": 0.3, "amplitude": 0.2, "frequency_hz": 1.0}},
                    "joy_tool": {"type": "core.constant", "params": {"signal": "joy_tool", "value": 0.0}},
                    "control": {"type": "core.manual"}}}))
    runs = []
    for i in range(2):
        out = tmp_path / f"run{i}.npz"
        proc = subprocess.run([sys.executable, "-m", "felfw.cli.main", "sil", "firmware", str(out), "-c", str(layer),
                               "-d", "2", "--json"], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        assert json.loads(proc.stdout)["ticks"] == 200
        runs.append(compare.load_trace(out))
    result = compare.compare_traces(runs[0], runs[1])
    assert result == {"identical": True, "ticks": [200, 200], "same_clock": True, "signals": 4, "mismatched": {},
                      "only_in_reference": [], "only_in_split": []}
    # the joystick sine went through manual control to u1 unchanged: 0.3 +- 0.2
    assert np.max(runs[0]["u1"]) == np.max(runs[0]["joy_boom"]) and 0.49 < np.max(runs[0]["u1"]) <= 0.5
