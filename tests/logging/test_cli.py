"""felfw log info / export / recover and felfw plot, run as a user would."""

import json

from felfw.dataset import read_dataset

from .conftest import felfw
from .test_export import N, write_machine_log


def test_info_export_recover_and_plot_from_the_command_line(tmp_path):
    log = tmp_path / "lift-07.mcap"
    write_machine_log(log)

    info = json.loads(felfw("log", "info", log, "--json", check=True).stdout)
    assert info["complete"] and info["lost"] == 10  # the 10 theta2 samples the log lacks
    assert info["signals"]["theta2"]["gap_list"] == [{"after_seq": 299, "missing": 10}]
    assert info["signals"]["theta1"]["count"] == N and info["signals"]["rpm"]["rate_hz"] == 10.0

    rep = json.loads(felfw("log", "export", log, "--dataset", tmp_path / "ds", "--loader", "RL-80",
                           "--implement", "bucket-200", "--json", check=True).stdout)
    assert rep["runs"][0]["rows"] == N - 21
    assert len(read_dataset(tmp_path / "ds").runs[0]) == N - 21

    cut = tmp_path / "cut.mcap"
    data = log.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    rec = json.loads(felfw("log", "recover", cut, tmp_path / "fixed.mcap", "--json", check=True).stdout)
    assert not rec["source_complete"] and rec["messages"] > 0
    fixed = json.loads(felfw("log", "info", tmp_path / "fixed.mcap", "--json", check=True).stdout)
    assert fixed["complete"] and fixed["messages"] == rec["messages"]

    out = json.loads(felfw("plot", log, "theta1", "p1a", "-o", tmp_path / "p.png", "--json", check=True).stdout)
    assert out["samples"] == {"theta1": N, "p1a": N} and (tmp_path / "p.png").stat().st_size > 10_000
    felfw("plot", log, "--report", "-o", tmp_path / "r.png", check=True)
    assert (tmp_path / "r.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_input_gets_one_line_and_exit_code_2(tmp_path):
    missing = felfw("log", "info", tmp_path / "nope.mcap")
    assert missing.returncode == 2 and missing.stderr.strip() == f"felfw: {tmp_path / 'nope.mcap'}: no such log file"
    junk = tmp_path / "junk.mcap"
    junk.write_text("not a log")
    bad = felfw("log", "info", junk)
    assert bad.returncode == 2 and "not an MCAP file" in bad.stderr and "Traceback" not in bad.stderr
    log = tmp_path / "a.mcap"
    write_machine_log(log)
    nosig = felfw("plot", log, "gamma", "-o", tmp_path / "x.png")
    assert nosig.returncode == 2 and "no signal 'gamma' in the log" in nosig.stderr
    assert len(nosig.stderr.strip().splitlines()) == 1
