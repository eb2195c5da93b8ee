"""log.mcap inside the firmware: every write of every signal, the faults, nothing lost."""

import numpy as np
import pytest

from felfw.config import load_config
from felfw.errors import ConfigError
from felfw.logbook.info import log_info
from felfw.logbook.reader import read_log
from felfw.runtime import run_stepped
from tests.core import helpers  # noqa: F401  (registers test.joystick)


def _cfg(path, **log_params):
    return load_config(overrides={"scheduler": {"rate_hz": 100}, "plugins": {
        "joy": {"type": "test.joystick", "params": {"deflection": 0.6, "fail_at_s": 1.0}},
        "manual": {"type": "core.manual", "params": {"sections": ["boom"]}},
        "boom": {"type": "core.constant", "rate_hz": 50,
                 "params": {"signal": "theta1", "unit": "rad", "value": 1.2, "amplitude": 0.2, "frequency_hz": 0.5}},
        "log": {"type": "log.mcap", "params": {"path": str(path), **log_params}},
    }})


def test_the_plugin_logs_every_write_and_the_fault_exactly_as_computed(tmp_path):
    path = tmp_path / "fw.mcap"
    result = run_stepped(_cfg(path), 3.0, record=["u1", "theta1"])
    log = read_log(path)
    info = log_info(log)
    assert info["complete"] and info["lost"] == 0 and info["gaps"] == 0
    assert info["logger"]["dropped_queue"] == 0 and result.report["log"]["dropped_queue"] == 0

    u1 = log.signal("u1")
    assert u1.topic == "fel/demo/cmd/u1" and u1.unit == "1" and u1.plane == "cmd"
    # the commands in the log are the ones the firmware computed, tick by tick, bit for bit
    assert np.array_equal(u1.stamp, result.t) and np.array_equal(u1.value, result.trace["u1"])
    assert u1.value[0] == 0.6 and u1.value[-1] == 0.0  # neutral after the joystick died at 1 s

    th = info["signals"]["theta1"]
    assert th["count"] == 150 and abs(th["rate_hz"] - 50.0) < 1e-9 and th["unit"] == "rad"
    assert th["seq_step"] == 1 and th["seq_step_from"] == "catalogue"
    joy = info["signals"]["joy_boom"]
    # written every tick until it failed at 1.0 s, then invalidated once by the core
    assert (joy["count"], joy["last_seq"], joy["invalid"]) == (101, 101, 1)

    faults = log.faults()
    assert [(f["plugin"], f["code"]) for f in faults] == [("joy", "plugin.exception")]
    assert faults[0]["t"] == pytest.approx(1.0)
    files = log.files
    assert files[0].metadata["loader"] == "RL-80" and files[0].metadata["implement"] == "bucket-200"
    assert files[0].metadata["source"] == "plugin"


def test_a_subset_of_signals_with_rotation_on(tmp_path):
    path = tmp_path / "sub.mcap"
    run_stepped(_cfg(path, signals=["u1"], rotate_mib=1.0), 3.5)
    assert (tmp_path / "sub-0000.mcap").is_file() and not path.exists()
    log = read_log(path)  # the recording's name finds its parts
    assert set(log.signals) == {"u1"} and log.signal("u1").seq.size == 350


def test_an_unknown_signal_is_a_config_error_naming_the_key(tmp_path):
    with pytest.raises(ConfigError, match=r"plugins\.log\.params\.signals: no plugin writes gamma"):
        run_stepped(_cfg(tmp_path / "x.mcap", signals=["u1", "gamma"]), 0.1)
