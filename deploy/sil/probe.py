#!/usr/bin/env python3
"""Small Zenoh probes run inside a sim-in-the-loop namespace; each prints one JSON object.

    probe.py connect CONFIG                      can this client open a session with the router?
    probe.py publish CONFIG KEY [--count N] [--rate-hz R] [--payload P]
    probe.py listen CONFIG KEY --seconds S [--ready-file F]
    probe.py wait CONFIG KEY --timeout S [--liveliness | --above X]
                                                 until a sample (a liveliness token; a signal > X) is there

listen counts samples per (key, payload) and records arrival times (monotonic s since start),
so the caller can see what arrived, what did not, and where the gaps were. It writes its
ready-file once its subscriber is declared, so a publisher started after it is not lost.
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
import threading
import time
from pathlib import Path

SIGNAL = struct.Struct("<ddQB")  # felfw signal v1: stamp, value, seq, valid (felfw/bus/encoding.py)


def _open(config: str):
    import zenoh

    return zenoh.open(zenoh.Config.from_file(config))


def connect(args) -> dict:
    try:
        session = _open(args.config)
    except Exception as exc:
        return {"connected": False, "error": (str(exc).splitlines() or [type(exc).__name__])[0]}
    try:
        return {"connected": len(list(session.info.routers_zid())) > 0, "error": None}
    finally:
        session.close()


def publish(args) -> dict:
    session = _open(args.config)
    try:
        pub = session.declare_publisher(args.key)
        period = 1.0 / args.rate_hz if args.rate_hz else 0.0
        t0 = time.monotonic()
        for i in range(args.count):
            pub.put(f"{args.payload}:{i}".encode())
            if period:
                time.sleep(max(0.0, t0 + (i + 1) * period - time.monotonic()))
        time.sleep(args.linger_s)  # let the last samples leave before the session closes
        return {"published": args.count, "key": args.key}
    finally:
        session.close()


def listen(args) -> dict:
    lock = threading.Lock()
    t0 = time.monotonic()
    counts: dict[str, int] = {}
    arrivals: list[float] = []

    def on_sample(sample) -> None:
        name = f"{sample.key_expr}|{sample.payload.to_bytes().decode(errors='replace').split(':')[0]}"
        with lock:
            counts[name] = counts.get(name, 0) + 1
            arrivals.append(round(time.monotonic() - t0, 4))

    session = _open(args.config)
    try:
        sub = session.declare_subscriber(args.key, on_sample)
        if args.ready_file:
            Path(args.ready_file).write_text("ready\n")
        time.sleep(args.seconds)
        sub.undeclare()
    finally:
        session.close()
    with lock:
        return {"counts": counts, "arrivals": arrivals}


def wait(args) -> dict:
    arrived = threading.Event()
    t0 = time.monotonic()
    session = _open(args.config)
    try:
        if args.liveliness:
            while not arrived.is_set() and time.monotonic() - t0 < args.timeout:
                if any(r.ok is not None for r in session.liveliness().get(args.key, timeout=0.5)):
                    arrived.set()
                else:
                    time.sleep(0.05)
        else:
            def on_sample(sample) -> None:
                if args.above is None:
                    arrived.set()
                    return
                payload = sample.payload.to_bytes()
                if len(payload) == SIGNAL.size:
                    _stamp, value, _seq, valid = SIGNAL.unpack(payload)
                    if valid and value > args.above:
                        arrived.set()

            sub = session.declare_subscriber(args.key, on_sample)
            arrived.wait(args.timeout)
            sub.undeclare()
    finally:
        session.close()
    return {"arrived": arrived.is_set(), "after_s": round(time.monotonic() - t0, 3), "key": args.key}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Zenoh probes for felfw sim-in-the-loop")
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("connect")
    c.add_argument("config")
    p = sub.add_parser("publish")
    p.add_argument("config")
    p.add_argument("key")
    p.add_argument("--count", type=int, default=20)
    p.add_argument("--rate-hz", type=float, default=0.0)
    p.add_argument("--payload", default="probe")
    p.add_argument("--linger-s", type=float, default=0.3)
    li = sub.add_parser("listen")
    li.add_argument("config")
    li.add_argument("key")
    li.add_argument("--seconds", type=float, required=True)
    li.add_argument("--ready-file", default=None)
    w = sub.add_parser("wait")
    w.add_argument("config")
    w.add_argument("key")
    w.add_argument("--timeout", type=float, required=True)
    w.add_argument("--liveliness", action="store_true")
    w.add_argument("--above", type=float, default=None, help="wait for a valid signal sample above this value")
    args = ap.parse_args(argv)
    result = {"connect": connect, "publish": publish, "listen": listen, "wait": wait}[args.cmd](args)
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
