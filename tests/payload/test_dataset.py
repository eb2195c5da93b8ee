"""The CSV + dataset.json reader/writer: round trip and one clear error line per bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from felfw.dataset import Run, read_dataset, read_run_csv, write_dataset
from felfw.errors import DataError


def _columns(n=200, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    return {
        "t": t,
        "theta1": np.radians(60 + 20 * t),
        "theta2": np.radians(10 - 20 * t),
        "p1a": 80e5 + rng.normal(0, 5e4, n),
        "p1b": 3e5 + rng.normal(0, 5e4, n),
        "p2a": 2.5e5 + rng.normal(0, 5e4, n),
        "p2b": 40e5 + rng.normal(0, 5e4, n),
        "pitch": np.full(n, 0.05),
        "payload_kg": np.full(n, 400.0),
    }


def _write(tmp_path, **overrides):
    runs = [
        Run("cal-empty.csv", "calibration", 0.0, _columns(seed=1)),
        Run("lift-01.csv", "test", 400.0, _columns(seed=2), meta={"scenario": "lift"}),
    ]
    return write_dataset(tmp_path / "ds", "RL-80", "bucket-200", runs)


def test_round_trip_keeps_values_to_sensor_precision(tmp_path):
    _write(tmp_path)
    ds = read_dataset(tmp_path / "ds")
    assert (ds.loader, ds.implement) == ("RL-80", "bucket-200")
    assert [r.role for r in ds.runs] == ["calibration", "test"]
    assert ds.runs[1].meta == {"scenario": "lift"}
    ref = _columns(seed=2)
    for k, v in ref.items():
        # 12 significant digits: 1e-5 Pa at 80 bar, far under the 0.5 bar sensor noise
        assert np.max(np.abs(ds.runs[1][k] - v)) <= 1e-11 * max(1.0, np.max(np.abs(v)))
    blind = ds.test_runs[0].blinded()
    assert blind.payload_kg is None and "payload_kg" not in blind


def _assert_one_line(root, where, expect):
    with pytest.raises(DataError) as exc:
        read_dataset(root)
    msg = str(exc.value)
    assert "\n" not in msg and where in msg and expect in msg, msg


def _corrupt_csv(tmp_path, edit):
    ds = _write(tmp_path)
    p = ds.root / "lift-01.csv"
    lines = p.read_text().splitlines()
    edit(lines)
    p.write_text("\n".join(lines) + "\n")
    return ds.root


def _replace_col(lines, col, row, value):
    # row is the index in the file, header = 0, so CSV line = row + 1
    hdr = lines[0].split(",")
    j = hdr.index(col)
    f = lines[row].split(",")
    f[j] = value
    lines[row] = ",".join(f)


def _scale_col(lines, col, factor):
    hdr = lines[0].split(",")
    j = hdr.index(col)
    for i in range(1, len(lines)):
        f = lines[i].split(",")
        f[j] = repr(float(f[j]) * factor)
        lines[i] = ",".join(f)


@pytest.mark.parametrize(
    "edit, expect",
    [
        (lambda L: [L.__setitem__(i, ",".join(x for k, x in enumerate(L[i].split(",")) if k != 3)) for i in range(len(L))], "missing required column p1a"),
        (lambda L: _replace_col(L, "p1b", 57, "nan"), "line 58: p1b is nan"),
        (lambda L: _replace_col(L, "p2a", 20, "inf"), "line 21: p2a is inf"),
        (lambda L: _replace_col(L, "t", 40, "0.1"), "line 41: t = 0.1 s is not after"),
        (lambda L: _scale_col(L, "p1a", 1e-5), "column p1a: max"),
        (lambda L: _scale_col(L, "theta1", 180 / math.pi), "column theta1"),
        (lambda L: _scale_col(L, "theta2", 180 / math.pi), "column theta2"),
        (lambda L: _replace_col(L, "theta2", 9, "abc"), "line 10: theta2 = 'abc' is not a number"),
    ],
)
def test_bad_csv_gives_one_line_naming_file_and_place(tmp_path, edit, expect):
    _assert_one_line(_corrupt_csv(tmp_path, edit), "lift-01.csv", expect)


def test_bar_is_named_as_such(tmp_path):
    root = _corrupt_csv(tmp_path, lambda L: _scale_col(L, "p1a", 1e-5))
    with pytest.raises(DataError, match="looks like bar"):
        read_dataset(root)


def _edit_manifest(tmp_path, edit):
    ds = _write(tmp_path)
    m = ds.root / "dataset.json"
    m.write_text(edit(m.read_text()))
    return ds.root


@pytest.mark.parametrize(
    "edit, expect",
    [
        (lambda s: s.replace("lift-01.csv", "lift-99.csv"), "file lift-99.csv does not exist"),
        (lambda s: s.replace('"test"', '"validation"'), "unknown role 'validation'"),
        (lambda s: s[:-5], "malformed JSON"),
        (lambda s: s.replace("RL-80", "RL-99"), "unknown loader 'RL-99'"),
        (lambda s: s.replace("bucket-200", "spoon"), "unknown implement 'spoon'"),
        (lambda s: json.dumps({**json.loads(s), "runs": [{"file": "cal-empty.csv", "role": "calibration"}]}), "needs its known payload_kg"),
    ],
)
def test_bad_manifest_gives_one_line(tmp_path, edit, expect):
    _assert_one_line(_edit_manifest(tmp_path, edit), "dataset.json", expect)


def test_writer_refuses_bad_data(tmp_path):
    cols = _columns()
    cols["p1a"] = cols["p1a"] / 1e5  # bar
    with pytest.raises(DataError, match="p1a"):
        write_dataset(tmp_path / "w", "RL-80", "bucket-200", [Run("a.csv", "test", None, cols)])
    assert not (tmp_path / "w" / "dataset.json").exists()


def test_read_run_csv_direct(tmp_path):
    _write(tmp_path)
    data = read_run_csv(tmp_path / "ds" / "cal-empty.csv")
    assert len(data["t"]) == 200
    with pytest.raises(DataError, match="no such file"):
        read_run_csv(tmp_path / "nope.csv")
