"""The wall clock: absolute deadlines, real-time options that degrade gracefully."""

import json

import yaml

from .conftest import felfw


def test_realtime_priority_and_affinity_never_stop_the_loop(tmp_path):
    # SCHED_FIFO may or may not be permitted here: either it applies, or one warning line says why not
    layer = tmp_path / "rt.yaml"
    layer.write_text(yaml.safe_dump({
        "bus": {"enabled": False},
        "scheduler": {"realtime": {"priority": 10, "cpus": [0]}},
        "plugins": {"joy": {"type": "core.constant", "params": {"signal": "joy_boom", "value": 0.1}},
                    "manual": {"type": "core.manual", "params": {"sections": ["boom"]}}}}))
    proc = felfw("run", "--config", layer, "--duration", "1.5", "--json", timeout=60)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["clock"] == "wall"
    assert report["ticks"] + report["skipped_ticks"] == 150  # skipped ticks are counted, never bunched
    assert 0.8 <= report["realtime_factor"] <= 1.2
    warnings = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(warnings) <= 2 and all("not applied" in w for w in warnings), proc.stderr


def test_wall_clock_skips_missed_ticks_instead_of_bunching():
    import time

    from felfw.clock import WallClock

    clock = WallClock(0.01)
    clock.start()
    k, late = clock.wait_tick(0)
    assert k == 0 and late < 0.01
    time.sleep(0.055)  # a 55 ms stall: ticks 1..5 are gone
    k, late = clock.wait_tick(1)
    assert k >= 5 and late < 0.01
    k2, _ = clock.wait_tick(k + 1)
    assert k2 == k + 1
