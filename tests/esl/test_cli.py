"""`felfw esl tune` and `felfw esl compare`: one JSON object, the issue's keys, one-line errors."""

import json
import subprocess
import sys

CELL_KEYS = {"controller", "scenario", "payload_kg", "steady_error_deg", "peak_error_deg", "rms_error_deg",
             "oscillation_hz", "valve_activity"}


def felfw(*args):
    return subprocess.run([sys.executable, "-m", "felfw.cli.main", *args], capture_output=True, text=True, timeout=300)


def test_tune_prints_the_bound_parameters_and_a_snippet():
    p = felfw("esl", "tune", "--loader", "RL-80", "--implement", "bucket-200", "--bound-deg", "1.0", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["feasible"] and out["guaranteed_bound_deg"]["lowering"] <= 1.0
    assert out["parameters"]["k"] > 0 and out["parameters"]["observer_bandwidth"] > 0
    assert "esl.controller" in out["config_snippet"]
    # the boom mode bounds the observer (E9): the parameters respect the practical limits
    assert out["parameters"]["observer_bandwidth"] <= out["limits"]["boom_mode_rad_s"] + 1e-6


def test_compare_cells_have_exactly_the_issue_keys():
    p = felfw("esl", "compare", "--controllers", "proposed,pi", "--scenarios", "lower-medium", "--payloads", "empty", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert [c["controller"] for c in out["cells"]] == ["proposed", "pi"]
    for c in out["cells"]:
        assert set(c) == CELL_KEYS
        assert c["payload_kg"] == 0.0 and c["steady_error_deg"] < 0.5


def test_bad_names_are_one_line_errors():
    p = felfw("esl", "compare", "--controllers", "lqr", "--json")
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.count("\n") == 1 and "unknown controller lqr" in p.stderr
    p = felfw("esl", "compare", "--scenarios", "lower-sideways", "--controllers", "p", "--json")
    assert p.returncode == 2 and "lower-sideways" in p.stderr and "Traceback" not in p.stderr
    p = felfw("esl", "tune", "--bound-deg", "0")
    assert p.returncode == 2 and "--bound-deg" in p.stderr
