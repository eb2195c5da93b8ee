"""The sim-in-the-loop rig across network namespaces: firmware, plant and tools hosts behind the
felfw router. Runs as root where namespaces can be made; skipped with the reason elsewhere."""

from __future__ import annotations

import pytest

from tests.deploy.conftest import deploy_module

rig_mod = deploy_module("sil/rig.py")
checks = deploy_module("sil/checks.py")
split = deploy_module("sil/split.py")
REASON = rig_mod.unavailable_reason()

pytestmark = [pytest.mark.netns, pytest.mark.skipif(REASON is not None, reason=f"no network namespaces: {REASON}")]


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    with rig_mod.Rig(tmp_path_factory.mktemp("sil")) as r:
        yield r
    assert r.namespaces() == []  # every namespace the rig made is gone


def test_hosts_reach_the_router_and_nothing_else(rig):
    result = checks.isolation(rig)
    assert result["reach"] == {"fw->router": "ok", "plant->router": "ok", "tools->router": "ok",
                               "fw->plant host": "ENETUNREACH", "tools->fw host": "ENETUNREACH"}


def test_a_client_with_wrong_credentials_cannot_connect(rig):
    assert checks.credentials(rig)["connected"] == {"tool": True, "wrong password": False, "unknown user": False,
                                                     "no credentials": False}


def test_an_authenticated_tool_cannot_publish_commands(rig):
    result = checks.tool_cannot_command(rig, count=50)
    assert (result["firmware_saw_from_tool"], result["firmware_saw_from_plant"]) == (0, 50)


def test_a_scenario_split_across_the_hosts_in_lockstep_is_bit_identical_to_the_in_process_run(rig):
    result = split.lockstep_run(rig, scenario="work-cycle", duration_s=10.0, seed=3, payload="half")
    comparison = result["comparison"]
    assert comparison["mismatched"] == {} and comparison["same_clock"] and comparison["identical"]
    assert comparison["ticks"] == [1000, 1000] and comparison["signals"] >= 40
    assert comparison["only_in_reference"] == [] and comparison["only_in_split"] == []
    assert result["firmware_faults"] == [] and result["plant"]["stopped_by"] == "firmware stopped"
    # the tools host recorded the run through the router without a gap in any sequence
    assert result["logger"]["lost"] == 0 and result["logger"]["signals"] >= 40


def test_cutting_the_plants_link_gives_the_safe_state_within_the_timeouts_and_restoring_it_recovers(rig):
    r = split.link_fault_run(rig, scenario="lift-slow", cut_s=2.0, duration_s=9.0, joystick_timeout_s=0.1,
                             sensor_timeout_s=0.05)
    tick = r["tick_s"]
    assert r["u1_before_cut"] == 0.45  # the driver was lifting when the link went
    assert r["outage_s"][1] - r["outage_s"][0] >= 2.0 - tick  # nothing crossed the cut link
    # neutral valve command at the first tick the joystick sample is older than its timeout: the
    # timeout + the interval from the tick before (one tick, unless a stalled VM made the wall
    # clock skip ticks there: then the first tick that could see it; a skip is at most a few)
    assert tick - 1e-9 <= r["tick_interval_at_neutral_s"] <= 5 * tick
    assert r["safe_latency_s"] <= 0.1 + r["tick_interval_at_neutral_s"] + 1e-9
    # the sensor watchdog flagged the stale angles within its timeout (+ the tick it runs in)
    assert tick - 1e-9 <= r["tick_interval_at_detection_s"] <= 5 * tick
    assert r["detect_latency_s"] <= 0.05 + r["tick_interval_at_detection_s"] + 1e-9
    assert {"sensor.stale.theta1", "sensor.stale.p1a"} <= set(r["sensor_faults"])
    assert r["ticks_commanding_on_stale_data"] == 0 and r["ticks_tilting_on_stale_angles"] == 0
    assert r["ticks_flagged_healthy_on_stale_angles"] == 0  # the detection bound's per-tick form
    # after the restore: fresh joystick samples drive the lift section again within the same
    # joystick timeout that took it to neutral, and the watchdog's flags come back once its
    # faults cleared
    assert r["u1_follows_joystick_after"] and r["reengaged_at_s"] - r["outage_s"][1] <= 0.1 + 1e-9
    assert r["watchdog_healthy_again_at_s"] > r["outage_s"][1]


def test_a_rig_that_fails_to_start_leaves_no_namespace_behind(tmp_path, monkeypatch):
    def broken_router(self):
        raise rig_mod.RigError("router refused to start (simulated)")

    monkeypatch.setattr(rig_mod.Rig, "start_router", broken_router)
    r = rig_mod.Rig(tmp_path)
    with pytest.raises(rig_mod.RigError, match="simulated"):
        with r:
            pass
    assert r.namespaces() == []
