"""payload.rls in the scheduler: a recorded run replayed into the signal table."""

from __future__ import annotations

import numpy as np
import pytest

from felfw.config import load_config
from felfw.errors import ConfigError
from felfw.estimation.calibration_file import write_calibration
from felfw.runtime import run_stepped

from .replay import RUNS, replay_config
from .synthetic import synthetic_run


@pytest.fixture(scope="module")
def calibration_file(rl80_bucket, tmp_path_factory):
    *_, cal = rl80_bucket
    return write_calibration(tmp_path_factory.mktemp("cal") / "payload.yaml", cal)


def _config(calibration_file, key, columns, **params):
    return replay_config("RL-80", "bucket-200", key, columns, calibration_file=str(calibration_file), **params)


def test_plugin_publishes_a_trusted_estimate_and_stores_a_load(rl80_bucket, calibration_file):
    model, regs, *_ = rl80_bucket
    run = synthetic_run(model, "p.csv", "test", 750.0, speed_deg_s=8.0, seed=11)
    data = dict(run.data)
    n = len(data["t"])
    data["weigh_store"] = np.where(np.arange(n) > n - 20, 1.0, 0.0)  # the driver presses "store" at the end
    RUNS["lift"] = data
    cols = ["theta1", "theta2", "p1a", "p1b", "p2a", "p2b", "pitch", "weigh_store"]
    cfg = _config(calibration_file, "lift", cols, target_kg=2000.0)
    res = run_stepped(cfg, n / 100.0, record=["payload_est_kg", "payload_std_kg", "payload_valid", "payload_total_kg", "payload_remaining_kg"])
    assert not res.faults, res.faults
    est, valid = res.trace["payload_est_kg"], res.trace["payload_valid"]
    assert valid[-1] == 1.0
    assert abs(est[-1] - 750.0) <= 0.01 * regs.full_scale_kg
    assert 0 < res.trace["payload_std_kg"][-1] <= 0.005 * regs.full_scale_kg
    assert abs(res.trace["payload_total_kg"][-1] - est[-1]) < 1.0  # stored once, at the press
    assert res.trace["payload_remaining_kg"][-1] == pytest.approx(2000.0 - res.trace["payload_total_kg"][-1])
    report = res.report["payload"]  # the plugin's own figures in `felfw run --json`
    assert report["loads"] == 1 and report["valid"] is True and report["resets"] >= 1


def test_plugin_refuses_a_calibration_of_another_machine(rl80_bucket, calibration_file):
    RUNS.setdefault("lift", {"t": np.zeros(1)})
    plugins = {"payload": {"type": "payload.rls", "params": {"calibration_file": str(calibration_file)}},
               "replay": {"type": "test.replay", "params": {"key": "lift", "columns": ["theta1", "theta2", "p1a", "p1b", "p2a", "p2b"]}}}
    cfg = load_config("RL-60", "pallet-fork", overrides={"bus": {"enabled": False}, "plugins": plugins})
    with pytest.raises(ConfigError, match="calibrated for RL-80 \\+ bucket-200"):
        run_stepped(cfg, 0.1)


def test_the_totals_follow_a_stored_load_and_a_live_target_change(rl80_bucket, calibration_file):
    """The plugin counts its totals when a command acts or the target changes, not per tick:
    payload_remaining_kg moves with the store press and, after a live change of target_kg
    (the bus's param path), from the new target."""
    from felfw.config.changes import check_change
    from felfw.runtime import run

    model, regs, *_ = rl80_bucket
    data = dict(synthetic_run(model, "p.csv", "test", 750.0, speed_deg_s=8.0, seed=11).data)
    n = len(data["t"])
    data["weigh_store"] = np.where(np.arange(n) > n - 50, 1.0, 0.0)
    RUNS["lift-target"] = data
    cols = ["theta1", "theta2", "p1a", "p1b", "p2a", "p2b", "pitch", "weigh_store"]
    cfg = _config(calibration_file, "lift-target", cols, target_kg=2000.0)
    at = n - 25

    def started(sched):
        def inject(k, t):
            if k == at:
                sched.request_params("payload", check_change(sched, "payload", {"target_kg": 1500.0}))

        sched.after_tick.append(inject)

    res = run(cfg, n / 100.0, bus=False, record=["payload_total_kg", "payload_remaining_kg"], on_started=started)
    total, remaining = res.trace["payload_total_kg"], res.trace["payload_remaining_kg"]
    assert total[n - 60] == 0.0 and remaining[n - 60] == 2000.0
    assert abs(total[at - 5] - 750.0) <= 0.01 * regs.full_scale_kg  # stored once, at the press
    assert remaining[at - 5] == 2000.0 - total[at - 5]
    assert remaining[-1] == 1500.0 - total[-1] and total[-1] == total[at - 5]
