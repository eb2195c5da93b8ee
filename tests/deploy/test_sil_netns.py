"""The sim-in-the-loop rig across network namespaces: firmware, plant and tools hosts behind the
felfw router. Runs as root where namespaces can be made; skipped with the reason elsewhere."""

from __future__ import annotations

import pytest

from tests.deploy.conftest import deploy_module

rig_mod = deploy_module("sil/rig.py")
checks = deploy_module("sil/checks.py")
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


def test_cutting_the_plants_link_stops_its_samples_and_restoring_it_brings_them_back(rig):
    result = checks.link_cut(rig, rate_hz=50.0, before_s=1.5, cut_s=2.0, after_s=3.0)
    # nothing crosses a cut link; the client reconnects by itself within the lease + retry
    assert result["largest_gap_s"] >= 2.0
    assert result["received_after_restore"] >= 50  # at least 1 s of the 3 s after the restore
    assert result["received"] < result["published"]  # what was sent into the cut is lost, not queued


def test_a_rig_that_fails_to_start_leaves_no_namespace_behind(tmp_path, monkeypatch):
    def broken_router(self):
        raise rig_mod.RigError("router refused to start (simulated)")

    monkeypatch.setattr(rig_mod.Rig, "start_router", broken_router)
    r = rig_mod.Rig(tmp_path)
    with pytest.raises(rig_mod.RigError, match="simulated"):
        with r:
            pass
    assert r.namespaces() == []
