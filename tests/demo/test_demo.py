"""felfw demo as a new user runs it: one command, a summary, a report folder, true figures."""

import json
import subprocess
import sys

import pytest


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "report"
    proc = subprocess.run([sys.executable, "-m", "felfw.cli.main", "demo", "--out", str(out), "--no-bus", "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(proc.stdout)


def test_demo_writes_the_report_folder(demo):
    out, s = demo
    for name in ("report.png", "summary.json", "run.mcap", "payload-calibration.yaml"):
        assert (out / name).stat().st_size > 1000, name
    assert json.loads((out / "summary.json").read_text())["ticks"] == s["ticks"] == 4000


def test_demo_figures_meet_the_targets(demo):
    _, s = demo
    # the proposed ESL law holds the implement in the work cycle (goal <= 0.5 deg steady)
    assert s["esl"]["controller"] == "proposed"
    assert s["esl"]["steady_error_deg"]["lifting"] <= 0.5 and s["esl"]["steady_error_deg"]["lowering"] <= 0.5
    assert s["esl"]["max_error_lifting_deg"] <= 2.0 and s["esl"]["max_error_lowering_deg"] <= 2.0
    # the full bucket is weighed within 1 % of full scale (1200 kg)
    p = s["payload"]
    assert p["trusted"] and p["truth_kg"] == 1200 and p["error_fs_pct"] <= 1.0
    assert s["faults"] == [] and s["overruns"] == 0


def test_demo_log_holds_every_tick(demo):
    from felfw.logbook.reader import read_log

    out, s = demo
    log = read_log(out / "run.mcap")
    u2 = log.signal("u2")
    assert len(u2.value) == s["ticks"]
