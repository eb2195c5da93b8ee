"""Completeness from sequence numbers: gaps, losses, duplicates, restarts, decimation."""

import json

import numpy as np

from felfw.logbook.info import infer_step, log_info, seq_completeness
from felfw.logbook.reader import read_log
from felfw.logbook.writer import RotatingLog

from .helpers import add_sample


def test_losses_are_counted_exactly_from_the_holes():
    seq = np.r_[1:101, 104:201, 205:301].astype(np.uint64)  # 101..103 and 201..204 missing
    c = seq_completeness(seq)
    assert (c["lost"], c["gaps"], c["duplicates"], c["restarts"]) == (7, 2, 0, 0)
    assert c["gap_list"] == [{"after_seq": 100, "missing": 3}, {"after_seq": 200, "missing": 4}]


def test_a_late_start_is_not_a_loss_and_a_reorder_is_not_either():
    late = np.arange(5000, 6000, dtype=np.uint64)  # the logger joined at seq 5000
    assert seq_completeness(late)["lost"] == 0
    swapped = np.array([1, 2, 4, 3, 5, 6], dtype=np.uint64)
    c = seq_completeness(swapped)
    assert (c["lost"], c["out_of_order"]) == (0, 1)
    dup = np.array([1, 2, 2, 3], dtype=np.uint64)
    assert seq_completeness(dup)["duplicates"] == 1


def test_a_writer_restart_starts_a_new_segment():
    seq = np.r_[1:5001, 1:101, 103:201].astype(np.uint64)  # restarted after 5000, then 101, 102 lost
    c = seq_completeness(seq)
    assert (c["restarts"], c["lost"], c["gaps"]) == (1, 2, 1)


def test_a_decimated_signal_steps_by_its_divider():
    seq = np.arange(10, 10001, 10, dtype=np.uint64)
    assert infer_step(seq) == 10
    assert seq_completeness(seq, 10)["lost"] == 0
    holed = np.delete(seq, [100, 500, 501])
    assert seq_completeness(holed, 10)["lost"] == 3
    assert infer_step(np.r_[1:1000, 1002:2000].astype(np.uint64)) == 1  # a hole is not a step


def test_info_takes_the_step_from_the_catalogue_and_reports_rates(tmp_path):
    path = tmp_path / "i.mcap"
    log = RotatingLog(path)
    cat = {"signals": [{"name": "theta1", "unit": "rad", "plane": "sig", "writer": "fw", "rate_hz": 100.0},
                       {"name": "p1a", "unit": "Pa", "plane": "sig", "writer": "fw", "rate_hz": 10.0}],
           "plugins": {"fw": {"rate_hz": 100.0}}}
    log.add("fel/rig/meta", "meta", {}, 1, 1, 0, json.dumps(cat).encode())
    for k in range(1, 1001):  # 10 s at 100 Hz; p1a published every 10th write (bus decimation)
        add_sample(log, "theta1", k * 0.01, 1.0, k)
        if k % 10 == 0 and k != 500:  # and one p1a sample lost
            add_sample(log, "p1a", k * 0.01, 5e6, k, unit="Pa")
    log.finish()
    info = log_info(read_log(path))
    th, p = info["signals"]["theta1"], info["signals"]["p1a"]
    assert abs(th["rate_hz"] - 100.0) < 1e-9
    assert (th["lost"], th["seq_step"], th["seq_step_from"]) == (0, 1, "catalogue")
    assert (p["lost"], p["gaps"], p["seq_step"]) == (1, 1, 10)
    assert info["lost"] == 1 and abs(info["duration_s"] - 9.99) < 1e-9
