"""A stand-in firmware for the logger tests: another process (multiprocessing *spawn*) that
publishes ~30 signals with the bus encodings and keys, answers the catalogue queryable and
publishes a fault every second, on loopback with scouting off.

Values are plausible SI numbers (angles in rad, pressures in Pa) so a recorded log exports
as a valid data set. Every signal is written and published once a tick, so its seq equals the
tick number and the recorder must see 1, 2, 3, ... without a hole.
"""

from __future__ import annotations

import math
import time

MACHINE = "rig"
TX_QUEUE_BATCHES = 16
WRITER = "fw"

# name, unit, plane, value(t)
SIGNALS = [
    ("theta1", "rad", "sig", lambda t: 1.2 + 0.3 * math.sin(0.5 * t)),
    ("theta2", "rad", "sig", lambda t: 0.37 - 0.3 * math.sin(0.5 * t)),
    ("p1a", "Pa", "sig", lambda t: 8.0e6 + 1.0e5 * math.sin(t)),
    ("p1b", "Pa", "sig", lambda t: 1.2e6),
    ("p2a", "Pa", "sig", lambda t: 3.0e6 + 5.0e4 * math.cos(t)),
    ("p2b", "Pa", "sig", lambda t: 0.9e6),
    ("ps", "Pa", "sig", lambda t: 9.4e6),
    ("ppb", "Pa", "sig", lambda t: 0.3e6),
    ("x1", "m", "sig", lambda t: 0.25 + 0.05 * math.sin(0.5 * t)),
    ("x2", "m", "sig", lambda t: 0.15),
    ("pitch", "rad", "sig", lambda t: 0.02),
    ("roll", "rad", "sig", lambda t: -0.01),
    ("imu_wx", "rad/s", "sig", lambda t: 0.0),
    ("imu_wy", "rad/s", "sig", lambda t: 0.001),
    ("imu_wz", "rad/s", "sig", lambda t: 0.0),
    ("imu_ax", "m/s^2", "sig", lambda t: 0.2),
    ("imu_ay", "m/s^2", "sig", lambda t: -0.1),
    ("imu_az", "m/s^2", "sig", lambda t: 9.81),
    ("rpm", "rpm", "sig", lambda t: 1500.0),
    ("temperature", "degC", "sig", lambda t: 45.0),
    ("joy_boom", "1", "sig", lambda t: 0.5 * math.sin(0.5 * t)),
    ("joy_tool", "1", "sig", lambda t: 0.0),
    ("esl_enable", "bool", "sig", lambda t: 1.0),
    ("gamma", "rad", "sig", lambda t: 0.0),
    ("gamma_ref", "rad", "sig", lambda t: 0.0),
    ("payload_est_kg", "kg", "sig", lambda t: 640.0),
    ("payload_std_kg", "kg", "sig", lambda t: 12.0),
    ("payload_valid", "bool", "sig", lambda t: 1.0),
    ("u1", "1", "cmd", lambda t: 0.4 * math.sin(0.5 * t)),
    ("u2", "1", "cmd", lambda t: 0.0),
    ("payload_kg", "kg", "truth", lambda t: 640.0),
]


def catalogue(rate_hz: float) -> dict:
    return {
        "machine": MACHINE, "rate_hz": rate_hz, "loader": "RL-80", "implement": "bucket-200",
        "signals": [{"name": n, "unit": u, "plane": p, "writer": WRITER, "rate_hz": rate_hz} for n, u, p, _ in SIGNALS],
        "plugins": {WRITER: {"rate_hz": rate_hz}},
    }


def publish(listen: str, rate_hz: float, duration_s: float, events, results) -> None:
    """Spawn target. ``events``: dict of multiprocessing Events 'matched' (a subscriber sees
    every key: publishing starts) and 'halfway'. ``results`` gets one dict at the end."""
    import zenoh

    from felfw.bus.encoding import encode_json, encode_signal, zenoh_encoding
    from felfw.bus.keys import fault_key, meta_key, signal_key
    from felfw.bus.session import make_config, open_session

    conf = make_config("peer", [listen], [])
    # The firmware's signal plane uses congestion control DROP: a put that finds Zenoh's
    # transmit queue full waits wait_before_drop (1 ms) and then drops. With the default queue
    # of 2 batches, a TX thread that gets no CPU for ~2 ms on a busy 2-core machine loses
    # samples before they ever reach the logger (seen: ~500 of 1.86 M in 60 s, on the DROP
    # plane only, with the logger's own queue never dropping). A deeper queue absorbs that.
    conf.insert_json5("transport/link/tx/queue/size/data", str(TX_QUEUE_BATCHES))
    session = open_session(conf)
    try:
        sig_enc = zenoh_encoding("signal")
        pubs = []
        for name, _, plane, fn in SIGNALS:
            cc = zenoh.CongestionControl.BLOCK if plane == "cmd" else zenoh.CongestionControl.DROP
            pubs.append((session.declare_publisher(signal_key(MACHINE, plane, name), encoding=sig_enc,
                                                   congestion_control=cc), fn))
        fault_pub = session.declare_publisher(fault_key(MACHINE, WRITER), encoding=zenoh_encoding("fault"),
                                              congestion_control=zenoh.CongestionControl.BLOCK)
        doc = encode_json(catalogue(rate_hz))

        def on_query(query) -> None:
            query.reply(query.key_expr, doc, encoding=zenoh_encoding("meta"))

        queryable = session.declare_queryable(meta_key(MACHINE), on_query)
        deadline = time.monotonic() + 60.0
        while not all(p.matching_status.matching for p, _ in pubs + [(fault_pub, None)]):
            if time.monotonic() > deadline:
                results.put({"error": "no subscriber matched within 60 s"})
                return
            time.sleep(0.01)
        events["matched"].set()
        n_ticks = int(round(duration_s * rate_hz))
        period = 1.0 / rate_hz
        faults = 0
        t0 = time.perf_counter()
        for k in range(1, n_ticks + 1):
            t = k * period
            for pub, fn in pubs:
                pub.put(encode_signal(t, fn(t), k, True))
            if k % int(rate_hz) == 0:
                faults += 1
                fault_pub.put(encode_json({"code": "test.tick", "plugin": WRITER, "tick": k, "t": t,
                                           "message": f"second {faults}", "severity": "warning", "active": True}))
            if k == n_ticks // 2:
                events["halfway"].set()
            wait = t0 + k * period - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
        results.put({"ticks": n_ticks, "faults": faults, "signals": len(pubs),
                     "late_s": time.perf_counter() - t0 - duration_s})
        queryable.undeclare()
    finally:
        session.close()
