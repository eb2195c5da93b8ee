#!/usr/bin/env python3
"""The felfw Zenoh router: a Python process in router mode (there is no zenohd package here).

    router.py --config /etc/felfw/zenoh/router.json5

Opens one Zenoh session in router mode with the config's authentication and access control,
tells systemd it is ready (READY=1, when started by a Type=notify unit), and keeps routing
until SIGTERM or SIGINT, then closes the session and exits 0.

It refuses a config under which the ACL would not hold: not router mode, access control off,
default permission not "deny", or multicast scouting on (a peer found by scouting could talk
to another peer directly, bypassing this router).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from pathlib import Path


class RouterConfigError(ValueError):
    """The config would not give the protection felfw relies on; one line naming what."""


def _get(conf, key: str):
    raw = conf.get_json(key)
    return json.loads(raw) if raw else None


def load_router_config(path: str | Path, listen: list[str] | None = None):
    """A checked zenoh.Config from the router's JSON5 file (listen endpoints optionally replaced)."""
    import zenoh

    path = Path(path)
    if not path.is_file():
        raise RouterConfigError(f"{path}: router config not found")
    try:
        conf = zenoh.Config.from_file(str(path))
    except Exception as exc:  # zenoh raises ZError with a multi-line message
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RouterConfigError(f"{path}: not a valid Zenoh config: {first}") from None
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    check_router_config(conf, str(path))
    return conf


def check_router_config(conf, where: str) -> None:
    if _get(conf, "mode") != "router":
        raise RouterConfigError(f"{where}: mode = {_get(conf, 'mode')!r}: the felfw router must be mode \"router\"")
    if _get(conf, "access_control/enabled") is not True:
        raise RouterConfigError(f"{where}: access_control.enabled is not true: tools could command the valves")
    if _get(conf, "access_control/default_permission") != "deny":
        raise RouterConfigError(f"{where}: access_control.default_permission must be \"deny\"")
    if _get(conf, "scouting/multicast/enabled") is not False:
        raise RouterConfigError(f"{where}: scouting.multicast.enabled must be false: scouted peers bypass the ACL")
    dictionary = _get(conf, "transport/auth/usrpwd/dictionary_file")
    if not dictionary:
        raise RouterConfigError(f"{where}: transport.auth.usrpwd.dictionary_file is not set: "
                                "unauthenticated clients would be let in")
    if not Path(dictionary).is_file():
        raise RouterConfigError(f"{where}: credentials dictionary {dictionary} not found")
    if not _get(conf, "listen/endpoints"):
        raise RouterConfigError(f"{where}: listen.endpoints is empty: nobody could connect")


def _notify(state: str) -> None:
    """sd_notify when running under systemd; the firmware's plugin holds the one implementation."""
    try:
        from plugins.systemd_notify import notify
    except ImportError:  # felfw not installed next to this script: nothing to tell
        return
    notify(state)


def run_router(conf, stop: threading.Event | None = None, on_ready=None) -> None:
    """Route until stop is set (by SIGTERM/SIGINT when run as a script)."""
    import zenoh

    stop = stop or threading.Event()
    try:
        session = zenoh.open(conf)
    except Exception as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RouterConfigError(f"cannot start the router: {first}") from None
    try:
        if on_ready is not None:
            on_ready(session)
        _notify("READY=1\nSTATUS=routing")
        stop.wait()
        _notify("STOPPING=1")
    finally:
        session.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="felfw Zenoh router (router mode, ACL + authentication)")
    ap.add_argument("--config", required=True, help="router JSON5 config (rendered by deploy/zenoh/render.py)")
    ap.add_argument("--listen", action="append", default=None,
                    help="replace the config's listen endpoints (repeatable), e.g. tcp/10.77.0.1:7447")
    args = ap.parse_args(argv)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())

    def ready(session) -> None:
        print(json.dumps({"router": str(session.zid()), "listen": args.listen or "from config"}), flush=True)

    try:
        conf = load_router_config(args.config, args.listen)
        run_router(conf, stop, ready)
    except RouterConfigError as exc:
        print(f"router: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
