"""Fault isolation: a failing plugin never takes the loop down and never leaves a valve open."""

import numpy as np
import pytest

from felfw.config import load_config
from felfw.runtime import run_stepped

from . import helpers  # noqa: F401  (registers the test plugin types)


def cfg(plugins):
    return load_config(overrides={"plugins": plugins})


@pytest.mark.parametrize("mode, code", [("raise", "plugin.exception"), ("error", "plugin.error")])
def test_failing_command_writer_goes_neutral_in_the_same_tick(mode, code):
    c = cfg({"valve": {"type": "test.valve", "params": {"command": 0.6, "fail_at_s": 0.5, "mode": mode}},
             "tick": {"type": "test.counter", "params": {"out": "alive"}}})
    res = run_stepped(c, 1.0, record=["u2", "alive"])
    k_fail = 50
    assert np.all(res.trace["u2"][:k_fail] == 0.6)
    assert np.all(res.trace["u2"][k_fail:] == 0.0)  # the failing tick itself already neutral
    assert res.trace["alive"][-1] == 100  # the scheduler kept running every tick
    assert [(f["code"], f["plugin"], f["tick"]) for f in res.faults] == [(code, "valve", k_fail)]
    assert res.report["plugins"]["valve"]["failed"] is True


def test_fallback_takes_over_the_same_signals():
    c = cfg({"valve": {"type": "test.valve", "fallback": "gentle", "params": {"command": 0.6, "fail_at_s": 0.3}},
             "gentle": {"type": "test.valve", "enabled": False, "params": {"command": 0.1}}})
    res = run_stepped(c, 1.0, record=["u2"])
    u2 = res.trace["u2"]
    assert np.all(u2[:30] == 0.6)
    assert u2[30] == 0.0  # neutral in the failing tick: the fallback runs from the next
    assert np.all(u2[31:] == 0.1)
    assert res.faults[0]["code"] == "plugin.exception" and "ZeroDivisionError" in res.faults[0]["message"]


def test_a_primary_failing_to_configure_starts_its_fallback_only_once_that_is_configured():
    from .helpers import ValveWriter

    # "a" sorts before "z": the fallback comes later in the order than the failing primary
    c = cfg({"a_valve": {"type": "test.valve", "fallback": "z_gentle", "params": {"fail_configure": True}},
             "z_gentle": {"type": "test.valve", "enabled": False, "params": {"command": 0.1}}})
    ValveWriter.lifecycle.clear()
    res = run_stepped(c, 0.2, record=["u2"])
    calls = [x for x in ValveWriter.lifecycle if x[0] == "z_gentle"]
    assert calls == [("z_gentle", "configure"), ("z_gentle", "activate")]
    assert np.all(res.trace["u2"] == 0.1)
    assert res.faults[0]["code"] == "plugin.configure" and res.faults[0]["plugin"] == "a_valve"


def test_fallback_must_not_write_other_signals():
    from felfw.errors import ConfigError
    from felfw.scheduler import Scheduler

    c = cfg({"valve": {"type": "test.valve", "fallback": "other"},
             "other": {"type": "test.counter", "enabled": False, "params": {"out": "zzz"}}})
    with pytest.raises(ConfigError, match="fallback of plugins.valve but writes 'zzz'"):
        Scheduler(c)


def test_outputs_of_failed_estimator_are_invalid_downstream():
    c = cfg({"valve": {"type": "test.valve", "params": {"fail_at_s": 0.2}},
             "copy": {"type": "core.passthrough", "params": {"input": "u2", "output": "u2_copy"}}})
    from felfw.scheduler import Scheduler

    s = Scheduler(c)
    s.start()
    s.run(30)
    assert s.signals["u2"].valid is False and s.signals["u2"].value == 0.0
    assert s.signals["u2_copy"].valid is False
    s.stop()


def test_dead_joystick_means_the_boom_stops():
    c = cfg({"joy": {"type": "test.joystick", "params": {"deflection": 0.7, "fail_at_s": 0.4}},
             "manual": {"type": "core.manual", "params": {"sections": ["boom"]}}})
    res = run_stepped(c, 1.0, record=["u1"])
    assert np.all(res.trace["u1"][:40] == 0.7)
    assert np.all(res.trace["u1"][40:] == 0.0)  # invalid joystick -> neutral in the same tick
    assert res.faults[0]["plugin"] == "joy"
