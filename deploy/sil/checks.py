"""Network checks on a running rig (deploy/sil/rig.py), each returning its measured figures.

Used by `felfw sil check` and by tests/deploy; a check never decides pass/fail itself beyond
reporting `ok`, so the caller sees the numbers behind the verdict.

- isolation: a host reaches its router address, and not another host (no forwarding).
- credentials: the tool's own config connects; a wrong password, an unknown user and no
  credentials at all are refused by the router.
- tool_cannot_command: an authenticated tool publishes on cmd/u1, cmd/u2 and param/*; the
  firmware host's subscriber sees none of it, while it sees the plant's ticks on the same
  subscription (the control that the path works).
- link_cut: the plant publishes at a fixed rate, its link is cut and restored; the firmware
  host sees the gap, then the samples again (the client reconnects by itself).
- firmware_link_cut: the same cut under a running firmware and plant (deploy/sil/split.py):
  safe state within the joystick and sensor timeouts, recovery once the samples return.
"""

from __future__ import annotations

import time

MACHINE = "sil"


def _tcp_reach(rig, host: str, address: str, port: int) -> str:
    """'ok', or the errno name of a TCP connect from inside host's namespace."""
    code = (
        "import socket, errno\n"
        "s = socket.socket(); s.settimeout(2)\n"
        f"try:\n    s.connect(({address!r}, {port})); print('ok')\n"
        "except OSError as e:\n    print(errno.errorcode.get(e.errno, 'timeout') if e.errno else 'timeout')\n"
    )
    return rig.run(host, [rig.python, "-c", code], timeout=30).stdout.strip()


def isolation(rig) -> dict:
    hosts = list(rig.hosts)
    reach = {f"{h}->router": _tcp_reach(rig, h, rig.router_address(h), rig.port) for h in hosts}
    reach["fw->plant host"] = _tcp_reach(rig, "fw", "10.77.2.2", 22)
    reach["tools->fw host"] = _tcp_reach(rig, "tools", "10.77.1.2", 22)
    ok = all(reach[f"{h}->router"] == "ok" for h in hosts) and reach["fw->plant host"] != "ok" \
        and reach["tools->fw host"] != "ok"
    return {"ok": ok, "reach": reach}


def credentials(rig) -> dict:
    wrong = rig.write_config("wrong-password", {"transport/auth/usrpwd/password": rig.passwords["tool"] + "x"})
    unknown = rig.write_config("unknown-user", {"transport/auth/usrpwd/user": "intruder"})
    anonymous = rig.write_config("anonymous", {"transport/auth/usrpwd": {}})
    outcome = {name: rig.probe("tools", "connect", path)["connected"]
               for name, path in (("tool", rig.config("tool")), ("wrong password", wrong),
                                  ("unknown user", unknown), ("no credentials", anonymous))}
    ok = outcome == {"tool": True, "wrong password": False, "unknown user": False, "no credentials": False}
    return {"ok": ok, "connected": outcome}


def tool_cannot_command(rig, count: int = 50) -> dict:
    ready = rig.workdir / "listen-ready"
    ready.unlink(missing_ok=True)
    listener = rig.spawn_probe("fw", "listen", rig.config("firmware"), f"fel/{MACHINE}/**", "--seconds", "6",
                               "--ready-file", ready)
    rig.wait_file(ready)
    time.sleep(0.5)  # the subscription reaches the router before anyone publishes
    keys = [f"fel/{MACHINE}/cmd/u1", f"fel/{MACHINE}/cmd/u2", f"fel/{MACHINE}/param/esl"]
    for key in keys:
        rig.probe("tools", "publish", rig.config("tool"), key, "--count", count, "--payload", "tool")
    rig.probe("plant", "publish", rig.config("plant"), f"fel/{MACHINE}/sim/tick/plant", "--count", count,
              "--payload", "plant")
    counts = rig.result(listener, timeout=60)["counts"]
    from_tool = sum(n for k, n in counts.items() if k.endswith("|tool"))
    from_plant = counts.get(f"fel/{MACHINE}/sim/tick/plant|plant", 0)
    return {"ok": from_tool == 0 and from_plant == count, "tool_published": count * len(keys),
            "firmware_saw_from_tool": from_tool, "plant_published": count, "firmware_saw_from_plant": from_plant}


def link_cut(rig, rate_hz: float = 50.0, before_s: float = 2.0, cut_s: float = 3.0, after_s: float = 4.0) -> dict:
    ready = rig.workdir / "cut-ready"
    ready.unlink(missing_ok=True)
    total_s = before_s + cut_s + after_s
    listener = rig.spawn_probe("fw", "listen", rig.config("firmware"), f"fel/{MACHINE}/sim/**", "--seconds",
                               total_s + 2.0, "--ready-file", ready)
    rig.wait_file(ready)
    time.sleep(0.3)
    publisher = rig.spawn_probe("plant", "publish", rig.config("plant"), f"fel/{MACHINE}/sim/tick/plant", "--count",
                                int(total_s * rate_hz), "--rate-hz", rate_hz, "--payload", "plant")
    time.sleep(before_s)
    rig.cut("plant")
    time.sleep(cut_s)
    rig.restore("plant")
    rig.result(publisher, timeout=total_s + 60)
    arrivals = rig.result(listener, timeout=60)["arrivals"]
    gaps = [b - a for a, b in zip(arrivals, arrivals[1:])]
    largest = max(gaps) if gaps else 0.0
    at = arrivals[gaps.index(largest)] if gaps else 0.0
    after = [t for t in arrivals if t > at + largest]
    return {"ok": largest >= cut_s and len(after) > 0, "published": int(total_s * rate_hz), "received": len(arrivals),
            "cut_s": cut_s, "largest_gap_s": round(largest, 3), "received_after_restore": len(after)}


def firmware_link_cut(rig) -> dict:
    from felfw.cli.sil import deploy_module

    return deploy_module("sil/split.py").link_fault_run(rig)


ALL = {"isolation": isolation, "credentials": credentials, "tool_cannot_command": tool_cannot_command,
       "link_cut": link_cut, "firmware_link_cut": firmware_link_cut}


def run_checks(rig, names: list[str] | None = None) -> dict:
    results = {name: ALL[name](rig) for name in (names or list(ALL))}
    return {"ok": all(r["ok"] for r in results.values()), **results}
