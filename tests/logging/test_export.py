"""A log as a run of the CSV + dataset.json format: exact values, no made-up samples."""

import numpy as np
import pytest

from felfw.dataset import read_dataset
from felfw.errors import DataError
from felfw.logbook.export import export_dataset
from felfw.logbook.writer import RotatingLog

from .helpers import add_sample

N = 1000  # 10 s at 100 Hz


def _value(name, k):
    t = k * 0.01
    return {
        "theta1": 1.2 + 0.3 * np.sin(0.5 * t), "theta2": 0.4 - 0.3 * np.sin(0.5 * t),
        "p1a": 8.0e6 + 1e5 * np.sin(t), "p1b": 1.2e6, "p2a": 3.0e6 + 5e4 * np.cos(t), "p2b": 0.9e6,
        "u1": 0.4 * np.sin(0.5 * t), "rpm": 1500.0 + k, "x1": 0.25, "payload_kg": 640.0,
    }[name]


def write_machine_log(path, skip=(), lost_theta2=range(300, 310), invalid_p1a=(50, 51), payload=640.0):
    log = RotatingLog(path)
    units = {"p1a": "Pa", "p1b": "Pa", "p2a": "Pa", "p2b": "Pa", "u1": "1", "rpm": "rpm", "x1": "m", "payload_kg": "kg"}
    for k in range(1, N + 1):
        t = k * 0.01
        for name in ("theta1", "theta2", "p1a", "p1b", "p2a", "p2b", "u1", "x1", "payload_kg"):
            if name in skip or (name == "theta2" and k in lost_theta2):
                continue
            value = payload if name == "payload_kg" else _value(name, k)
            valid = not (name == "p1a" and k in invalid_p1a) and not (name == "x1" and k > N // 2)
            plane = "cmd" if name == "u1" else "truth" if name == "payload_kg" else "sig"
            add_sample(log, name, t, value, k, valid, unit=units.get(name, "rad"), plane=plane)
        if k % 10 == 0:  # rpm at 10 Hz
            add_sample(log, "rpm", t, _value("rpm", k), k // 10, unit="rpm")
    log.finish()


def test_export_keeps_exact_values_and_drops_rows_it_cannot_fill(tmp_path):
    log_path = tmp_path / "lift-07.mcap"
    write_machine_log(log_path)
    report = export_dataset([[str(log_path)]], tmp_path / "ds", loader="RL-80", implement="bucket-200")
    (run_rep,) = report["runs"]
    assert run_rep["rows_from"] == "theta1"
    # 10 rows without a theta2 sample (never bridged), 2 with p1a invalid; 9 before the first rpm
    assert run_rep["dropped_rows_required"] == 12 and run_rep["dropped_rows_optional"] == 9
    assert run_rep["rows"] == N - 12 - 9
    # x1 went invalid half-way: 488 of the 988 rows with every required signal
    assert run_rep["left_out"] == {"x1": f"valid and fresh in {100 * 488 / 988:.1f}% of the rows"}

    ds = read_dataset(tmp_path / "ds")
    assert (ds.loader, ds.implement) == ("RL-80", "bucket-200")
    (run,) = ds.runs
    assert run.file == "lift-07.csv" and run.role == "test" and run.payload_kg == 640.0
    assert run.meta["t0_stamp_s"] == pytest.approx(0.10) and run.t[0] == 0.0
    k = np.rint((run.t + 0.10) / 0.01).astype(int)  # tick number of every row
    assert not set(range(300, 310)) & set(k) and 50 not in k and 51 not in k and k[0] == 10
    for name in ("theta1", "theta2", "p1a", "p2b", "u1"):
        expected = np.array([_value(name, i) for i in k])
        assert np.allclose(run[name], expected, rtol=1e-11, atol=0), name  # 12 significant digits
    # rpm comes at 10 Hz: each row holds the latest rpm sample, never one a period old
    assert np.array_equal(run["rpm"], 1500.0 + 10 * (k // 10))
    assert "x1" not in run and np.all(run["payload_kg"] == 640.0)


def test_runs_are_added_to_an_existing_data_set(tmp_path):
    for name in ("cal-empty", "lift-07"):
        write_machine_log(tmp_path / f"{name}.mcap", payload=0.0 if name == "cal-empty" else 640.0)
    export_dataset([[str(tmp_path / "cal-empty.mcap")]], tmp_path / "ds", "RL-80", "bucket-200", role="calibration")
    rep = export_dataset([[str(tmp_path / "lift-07.mcap")]], tmp_path / "ds")
    assert rep["kept_runs"] == ["cal-empty.csv"]
    ds = read_dataset(tmp_path / "ds")
    assert [(r.file, r.role, r.payload_kg) for r in ds.runs] == [("cal-empty.csv", "calibration", 0.0),
                                                                   ("lift-07.csv", "test", 640.0)]
    with pytest.raises(DataError, match="already has a run lift-07.csv"):
        export_dataset([[str(tmp_path / "lift-07.mcap")]], tmp_path / "ds")
    with pytest.raises(DataError, match="for loader RL-80, not RL-60"):
        export_dataset([[str(tmp_path / "lift-07.mcap")]], tmp_path / "ds", loader="RL-60")


def test_a_log_without_a_required_signal_is_refused_by_name(tmp_path):
    path = tmp_path / "short.mcap"
    write_machine_log(path, skip=("p2b",))
    with pytest.raises(DataError, match=r"has no p2b"):
        export_dataset([[str(path)]], tmp_path / "ds", "RL-80", "bucket-200")
    with pytest.raises(DataError, match="pass --loader and --implement"):
        write_machine_log(tmp_path / "ok.mcap")
        export_dataset([[str(tmp_path / "ok.mcap")]], tmp_path / "ds2")
