"""The firmware benchmark runs the cab firmware in its own process against a work cycle replayed
from another, and reports what docs/benchmarks.md documents. No figure is asserted against a
time: only that the run is the one described (every plugin ran every tick, the inputs arrived
over CAN and the IMU line, the commands went back, the bus carried the signals to a subscriber)."""

from __future__ import annotations

import pytest

from felfw.perf.firmware_bench import prepare_inputs, run_firmware

SECONDS = 3.0
PLUGINS = {"sensors", "imu", "gamma", "watchdog", "esl", "flow_limit", "payload", "valves", "sd_notify", "log"}


@pytest.fixture(scope="module")
def bench_run(tmp_path_factory, payload_calibration):
    inputs = prepare_inputs(tmp_path_factory.mktemp("bench"), calibration=payload_calibration, duration_s=8.0)
    return run_firmware(inputs, 100.0, SECONDS, "100hz")


def test_the_firmware_ran_every_plugin_on_the_replayed_inputs(bench_run):
    r = bench_run
    assert r["clock"] == "wall" and r["bus"] and r["rate_hz"] == 100.0
    assert PLUGINS <= set(r["plugins_run"])
    ticks = r["ticks"] + r["skipped_ticks"]
    assert abs(ticks - SECONDS * 100) <= 1
    for name in PLUGINS - {"sd_notify"}:
        assert r["plugins"][name]["mean_us"] > 0, name
    # the inputs arrived intact: no plugin failed and no frame or message was bad. A stall of this
    # shared VM longer than a timeout (50 ms) can still make a sample late: only that is allowed
    late = ("imu.timeout", "can.timeout", "sensor.stale.")
    assert all(code.startswith(late) for code in r["faults"]["codes"]), r["faults"]
    feed = r["feed"]
    assert "error" not in feed, feed
    assert feed["can_frames_sent"] > 5 * SECONDS * 100
    sensors, imu, log = (r["drivers"][n] for n in ("sensors", "imu", "log"))
    per_tick = feed["can_frames_sent"] / feed["ticks"]  # the feeder ran before and after the firmware
    assert sensors["frames"] + sensors["ignored"] >= 0.9 * per_tick * r["ticks"] and sensors["lost"] == 0
    assert imu["messages"] >= 0.9 * r["ticks"] and imu["corrupt"] == 0  # (the line drops while the port is closed)
    assert log["written"] > 10 * r["ticks"] and log["dropped_queue"] == 0
    # the valve commands came back every tick, the bus carried the signals to the feeder's subscriber
    assert feed["valve_frames_received"] >= 0.9 * r["ticks"]
    # the bus's put thread put every batch it was given before the firmware exited (a tick whose
    # signals nobody subscribes to yet queues none: the feeder's session, opened before the
    # firmware listens, finds it on Zenoh's connect retry, which took 1.6 of the 3 s with a CPU
    # hog beside the suite; the firmware's part is what follows the match)
    puts = r["bus_puts"]
    # from then on every tick's samples arrived: u1 and u2 (express, blocking) and the data plane
    assert feed["signal_samples_received"]["cmd"] >= 2 * puts["queued_ticks"] - 2
    assert feed["signal_samples_received"]["sig"] > 10 * puts["queued_ticks"]
    assert puts["put_ticks"] == puts["queued_ticks"] > 0 and puts["put_errors"] == 0
    # systemd's view: READY=1 at activate, then WATCHDOG=1 from tick 0 on at 10 Hz
    assert 0 < r["start_to_ready_s"] <= r["start_to_first_tick_s"]
    assert r["watchdog_pings"] >= 0.8 * SECONDS * 10


def test_the_report_has_the_documented_figures(bench_run):
    r = bench_run
    for key in ("p50", "p99", "max", "mean"):
        assert r["tick_us"][key] > 0
    assert r["tick_us"]["p50"] <= r["tick_us"]["p99"] <= r["tick_us"]["max"]
    for p in r["plugins"].values():
        assert {"p50_us", "p99_us", "mean_us"} <= set(p)
    # the core's own share: the tick less its plugins, a fraction of the tick
    assert 0.0 < r["core"]["share_of_tick"] < 1.0 and r["core"]["mean_us"] < r["tick_us"]["mean"]
    assert 0.0 < r["cpu_share"]["loop_thread"] <= r["cpu_share"]["process"] < 2.0
    assert 20.0 < r["rss_mb"]["steady"] <= r["rss_mb"]["peak"] + 1.0
    assert r["heavy_modules_at_start"] == []
    assert set(r["startup_s"]) == {"interpreter", "imports", "config_and_start"}
    # the work done while the loop waits for its deadline: the CAN ring's frames, the watchdog's pings.
    # Not before every tick: it runs only when the sleep leaves time before the deadline, which a
    # loaded VM takes (124 of 300 ticks with two fleet campaigns beside the suite on the 2 cores),
    # so this checks the mechanism runs in a good share of the ticks, not how often the VM lets it
    assert r["between_ticks_us"]["count"] >= 0.2 * r["ticks"] and r["between_ticks_us"]["p50"] > 0
    assert r["drivers"]["sd_notify"]["pings_between_ticks"] >= 0.2 * r["watchdog_pings"]
    # the loop ran under the cab's real-time policy, or the report says why not (an unprivileged
    # runner): the tail of a tick preempted by the machine's other tasks is not the firmware's
    rt = r["realtime"]
    assert (rt["policy"], rt["priority"]) == ("SCHED_FIFO", 80) or rt["priority_refused"], rt
    assert rt["cpus"] is None  # the cab's pinning names cores this machine may not have
