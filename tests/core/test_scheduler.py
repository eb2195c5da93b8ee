"""Ordering from data flow, rate dividers, phases, determinism."""

import numpy as np
import pytest

from felfw.config import load_config
from felfw.errors import ConfigError
from felfw.runtime import run_stepped
from felfw.scheduler import Scheduler

from . import helpers
from .helpers import Counter


def cfg(plugins, rate=100.0):
    return load_config(overrides={"scheduler": {"rate_hz": rate}, "plugins": plugins})


def test_order_follows_data_flow_not_config_order():
    c = cfg({
        "c": {"type": "test.counter", "params": {"out": "sc", "reads": ["sb"]}},
        "b": {"type": "test.counter", "params": {"out": "sb", "reads": ["sa"]}},
        "a": {"type": "test.counter", "params": {"out": "sa"}},
        "w": {"type": "test.counter", "params": {"out": "sw", "reads": ["sc"], "phase_name": "write"}},
        "r": {"type": "test.counter", "params": {"out": "sr", "reads": ["sw"], "phase_name": "read"}},
    })
    s = Scheduler(c)
    assert [x.name for x in s.order] == ["r", "a", "b", "c", "w"]
    Counter.log.clear()
    s.start()
    s.run(2)
    s.stop()
    assert [n for _, n in Counter.log] == ["r", "a", "b", "c", "w"] * 2


def test_read_of_later_phase_is_previous_tick():
    # r (read phase) reads sw written in the write phase: r sees last tick's count
    c = cfg({"w": {"type": "test.counter", "params": {"out": "sw", "phase_name": "write"}},
             "r": {"type": "core.passthrough", "params": {"input": "sw", "output": "echo"}}})
    res = run_stepped(c, 0.05, record=["sw", "echo"])
    # passthrough is in the update phase, before write: it sees the previous tick's value
    assert np.isnan(res.trace["echo"][0]) and list(res.trace["echo"][1:]) == list(res.trace["sw"][:-1])


def test_a_previous_tick_read_closes_a_feedback_loop_with_one_tick_of_delay():
    # esl reads the lift command of the limiter, which reads esl's tilt command: as two plain
    # reads that is a cycle; as a previous-tick read the writer runs after the reader
    c = cfg({
        "limiter": {"type": "test.counter", "params": {"out": "u1x", "reads": ["u2x"]}},
        "esl": {"type": "test.counter", "params": {"out": "u2x", "previous": ["u1x"]}},
        "manual": {"type": "test.counter", "params": {"out": "other", "previous": []}},
        "reader2": {"type": "test.counter", "params": {"out": "r2", "previous": ["other"]}},
    })
    s = Scheduler(c)
    order = [x.name for x in s.order]
    assert order.index("esl") < order.index("limiter") and order.index("reader2") < order.index("manual")
    Counter.seen.clear()
    s.start()
    s.run(3)
    s.stop()
    # the limiter wrote n in tick n-1 (n = 1, 2, 3): esl sees nothing, then 1, then 2
    seen = [v for who, name, v in Counter.seen if who == "esl"]
    assert seen[1:] == [1.0, 2.0]
    assert [v for who, name, v in Counter.seen if who == "reader2"][1:] == [1.0, 2.0]


@pytest.mark.parametrize("plugins, message", [
    ({"a": {"type": "test.counter", "params": {"out": "x", "reads": ["y"]}},
      "b": {"type": "test.counter", "params": {"out": "y", "reads": ["x"]}}}, "cycle in the update phase: a -> b"),
    ({"a": {"type": "test.counter", "params": {"out": "x", "reads": ["theta9"]}}}, "plugins.a reads 'theta9', but no plugin writes it"),
    ({"a": {"type": "test.counter", "params": {"out": "x"}}, "b": {"type": "test.counter", "params": {"out": "x"}}},
     "signal 'x' has two writers: plugins.a and plugins.b"),
])
def test_bad_graphs_are_rejected_naming_the_plugins(plugins, message):
    with pytest.raises(ConfigError, match=message):
        Scheduler(cfg(plugins))


def test_rate_divider_runs_plugin_every_nth_tick_with_its_own_dt():
    c = cfg({"fast": {"type": "test.counter", "params": {"out": "f"}},
             "slow": {"type": "test.counter", "rate_hz": 100, "params": {"out": "s"}}}, rate=1000)
    res = run_stepped(c, 1.0, record=["f", "s"])
    assert res.trace["f"][-1] == 1000 and res.trace["s"][-1] == 100
    assert res.report["plugins"]["slow"]["rate_hz"] == 100 and res.report["ticks"] == 1000


def test_rate_that_does_not_divide_is_rejected():
    with pytest.raises(ConfigError, match=r"plugins.slow.rate_hz = 300: must divide scheduler.rate_hz = 1000"):
        cfg({"slow": {"type": "test.counter", "rate_hz": 300, "params": {"out": "s"}}}, rate=1000)


def test_stepped_runs_are_bit_identical():
    c = cfg({"n": {"type": "test.noise", "params": {"seed": 7}},
             "p": {"type": "core.passthrough", "params": {"input": "noise", "output": "y", "gain": 3.0}}})
    a = run_stepped(c, 5.0, record=["noise", "y"])
    b = run_stepped(c, 5.0, record=["noise", "y"])
    assert a.trace["y"].tobytes() == b.trace["y"].tobytes() and np.std(a.trace["y"]) > 0
    assert a.t.tobytes() == b.t.tobytes()


def test_one_khz_base_rate_runs():
    c = cfg({"n": {"type": "test.noise"}}, rate=1000)
    res = run_stepped(c, 2.0)
    assert res.report["ticks"] == 2000 and res.report["sim_s"] == pytest.approx(2.0)


def test_helpers_module_is_used():
    assert helpers.Counter is Counter
