"""The felfw router on loopback: authentication and access control as deployed.

Every check has a positive control on the same path (the same subscriber sees the allowed
sender), so a silent network problem cannot pass for a working ACL. A denied put returns
normally to its sender: "cannot publish" is proved by the firmware's subscriber not seeing it.
"""

from __future__ import annotations

import json
import threading
import time

import pytest

from tests.deploy.conftest import deploy_module, open_client, wait_for

N = 40  # messages per sender and key
SETTLE_S = 0.5  # extra time for a straggling (wrongly allowed) sample after the control arrived


class Inbox:
    """A callback subscriber's thread-safe record of (key, payload)."""

    def __init__(self) -> None:
        self.items: list[tuple[str, bytes]] = []
        self._lock = threading.Lock()

    def __call__(self, sample) -> None:
        with self._lock:
            self.items.append((str(sample.key_expr), sample.payload.to_bytes()))

    def count(self, key: str | None = None, payload: bytes | None = None) -> int:
        with self._lock:
            return sum(1 for k, p in self.items if (key is None or k == key) and (payload is None or p == payload))


def _password_of(config_path) -> str:
    text = config_path.read_text()
    return text.split('password: "', 1)[1].split('"', 1)[0]


def test_clients_without_valid_credentials_are_refused(router, zenoh_configs):
    import zenoh

    endpoint = zenoh_configs["listen"]

    def attempt(auth: dict | None) -> bool:
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        if auth is not None:
            conf.insert_json5("transport/auth/usrpwd", json.dumps(auth))
        try:
            session = zenoh.open(conf)
        except Exception:
            return False
        ok = len(list(session.info.routers_zid())) == 1
        session.close()
        return ok

    tool_password = _password_of(zenoh_configs["tool"])
    outcomes = {
        "no credentials": attempt(None),
        "wrong password": attempt({"user": "tool", "password": tool_password + "x"}),
        "unknown user": attempt({"user": "intruder", "password": tool_password}),
        "firmware user, tool password": attempt({"user": "firmware", "password": tool_password}),
        "valid tool": attempt({"user": "tool", "password": tool_password}),
    }
    assert outcomes == {"no credentials": False, "wrong password": False, "unknown user": False,
                        "firmware user, tool password": False, "valid tool": True}


def test_only_the_firmware_commands_tools_and_plant_only_read(router, zenoh_configs):
    machine = "demo"
    fw = open_client(zenoh_configs["firmware"])
    tool = open_client(zenoh_configs["tool"])
    plant = open_client(zenoh_configs["plant"])
    try:
        at_fw, at_tool = Inbox(), Inbox()
        subs = [fw.declare_subscriber(f"fel/{machine}/**", at_fw), tool.declare_subscriber(f"fel/{machine}/**", at_tool)]
        tick_key = f"fel/{machine}/sim/tick/plant"
        plant_pub = plant.declare_publisher(tick_key)
        # The plant may publish its tick: waiting on matching also proves subscriber
        # declarations reach an allowed publisher through the ACL.
        assert wait_for(lambda: plant_pub.matching_status.matching)
        fw_pub = fw.declare_publisher(f"fel/{machine}/cmd/u1")
        assert wait_for(lambda: fw_pub.matching_status.matching)

        forbidden = [f"fel/{machine}/cmd/u1", f"fel/{machine}/cmd/u2", f"fel/{machine}/param/esl",
                     f"fel/{machine}/sig/theta1", f"fel/{machine}/fault/esl"]
        for _ in range(N):
            for key in forbidden:
                tool.put(key, b"tool")
                plant.put(key, b"plant")
            tool.put(tick_key, b"tool")  # a tool must not fake the plant either
        for i in range(N):
            plant_pub.put(b"plant")
            fw_pub.put(b"fw")
        assert wait_for(lambda: at_fw.count(tick_key, b"plant") == N and at_tool.count(f"fel/{machine}/cmd/u1", b"fw") == N)
        time.sleep(SETTLE_S)
        seen = {
            "firmware got the plant's ticks": at_fw.count(tick_key, b"plant"),
            "tool read the firmware's u1": at_tool.count(f"fel/{machine}/cmd/u1", b"fw"),
            "firmware got tool puts": at_fw.count(payload=b"tool"),
            "firmware got plant puts outside sim/": sum(at_fw.count(k, b"plant") for k in forbidden),
        }
        assert seen == {"firmware got the plant's ticks": N, "tool read the firmware's u1": N,
                        "firmware got tool puts": 0, "firmware got plant puts outside sim/": 0}
        for s in subs:
            s.undeclare()
    finally:
        for s in (plant, tool, fw):
            s.close()


def test_tools_ask_the_catalogue_but_cannot_get_or_set_params(router, zenoh_configs):
    machine = "demo"
    fw = open_client(zenoh_configs["firmware"])
    tool = open_client(zenoh_configs["tool"])
    impostor = open_client(zenoh_configs["tool"])
    try:
        param_calls: list[str] = []

        def on_param(query) -> None:
            param_calls.append(str(query.key_expr))
            query.reply(query.key_expr, b"real")

        meta_q = fw.declare_queryable(f"fel/{machine}/meta", lambda q: q.reply(q.key_expr, b'{"signals": []}'))
        param_q = fw.declare_queryable(f"fel/{machine}/param/*", on_param)
        # A tool offering its own param service (impersonating the firmware) is refused.
        fake = impostor.declare_queryable(f"fel/{machine}/param/*", lambda q: q.reply(q.key_expr, b"fake"))
        time.sleep(SETTLE_S)  # declarations propagate through the router

        def replies(session, key, payload=None, timeout=3.0):
            return [r.ok.payload.to_bytes() if r.ok is not None else b"error"
                    for r in session.get(key, payload=payload, timeout=timeout)]

        meta = replies(tool, f"fel/{machine}/meta")
        tool_param = replies(tool, f"fel/{machine}/param/esl", b'{"set": {"kp": 99}}', timeout=1.0)
        calls_after_tool = len(param_calls)
        fw_param = replies(fw, f"fel/{machine}/param/esl")
        assert {"tool meta replies": meta, "tool param replies": tool_param,
                "firmware saw tool param queries": calls_after_tool, "firmware's own param replies": fw_param} == \
               {"tool meta replies": [b'{"signals": []}'], "tool param replies": [],
                "firmware saw tool param queries": 0, "firmware's own param replies": [b"real"]}
        for q in (meta_q, param_q, fake):
            q.undeclare()
    finally:
        for s in (impostor, tool, fw):
            s.close()


@pytest.mark.parametrize("change, message", [
    ({"mode": "peer"}, "mode"),
    ({"access_control/enabled": False}, "access_control.enabled"),
    ({"access_control/default_permission": "allow"}, "default_permission"),
    ({"scouting/multicast/enabled": True}, "scouting.multicast"),
])
def test_router_refuses_a_config_under_which_the_acl_would_not_hold(zenoh_configs, change, message):
    import zenoh

    router = deploy_module("router.py")
    conf = zenoh.Config.from_file(str(zenoh_configs["router"]))
    router.check_router_config(conf, "router.json5")  # the rendered config passes
    for key, value in change.items():
        conf.insert_json5(key, json.dumps(value))
    with pytest.raises(router.RouterConfigError, match=message) as err:
        router.check_router_config(conf, "router.json5")
    assert "\n" not in str(err.value)


def test_router_tells_systemd_it_is_ready_and_stops_cleanly_on_sigterm(tmp_path, zenoh_configs):
    import os
    import socket

    from tests.deploy.conftest import RouterProcess

    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp_path / "notify"))
    notify.settimeout(10)
    r = RouterProcess(zenoh_configs["router"], env={**os.environ, "NOTIFY_SOCKET": str(tmp_path / "notify")})
    try:
        ready = notify.recv(4096).decode()
        rc = r.stop()
        stopping = notify.recv(4096).decode()
    finally:
        r.stop()
        notify.close()
    assert ready.startswith("READY=1") and stopping == "STOPPING=1" and rc == 0
