"""Data sets from the plant simulator (sim/), for the acceptance figures.

Each run is one SimSession driven like a driver with a self-levelling loader would: the boom
joystick held at a constant deflection over the stroke, and the tool kept at a world angle by a
simple proportional tilt loop with dead-zone compensation (a stand-in for ESL, so these data
don't depend on the ESL engineer's controller). Sensors as the simulator models them (noise,
resolution; pressure offsets where a run asks for them), plant friction on.
"""

from __future__ import annotations

import math

import numpy as np

from felfw.dataset import Run
from sim.scenario import Scenario, ScenarioFile
from sim.session import SimSession

COLUMNS = ("theta1", "theta2", "p1a", "p1b", "p2a", "p2b", "pitch", "roll", "temperature")
DEAD_ZONE = (-0.27, 0.22)  # loaders.json hydraulics.dead_zone_normalised_current
TILT_GAIN = 3.0  # normalised current per rad of world tool-angle error
TILT_DEADBAND = math.radians(0.3)


def sim_run(
    cfg,
    file: str,
    role: str,
    payload_kg: float,
    joy: float = 1.0,
    gamma_deg: float = 0.0,
    lower: bool = False,
    span_deg: tuple[float, float] = (48.0, 118.0),
    pitch_deg: float = 0.0,
    roll_deg: float = 0.0,
    rpm: float = 2000.0,
    seed: int = 0,
    sensors: dict | None = None,
    effects: str = "all",
    max_s: float = 90.0,
    hold_s: float = 1.5,
    temperature_degC: float = 40.0,
) -> Run:
    lo, hi = span_deg
    start, stop = (hi + 4.0, lo) if lower else (lo - 4.0, hi)
    spec = ScenarioFile.model_validate({
        "duration_s": max_s + hold_s + 5.0,
        "initial": {"theta1_deg": start, "gamma_deg": gamma_deg},
        "payload": float(payload_kg),
        "rpm": rpm,
        "ground": {"pitch_deg": pitch_deg, "roll_deg": roll_deg},
        "temperature_degC": temperature_degC,
        "sensors": sensors or {},
    })
    session = SimSession(cfg, Scenario(file, spec, f"tests/payload/sim_data.py:{file}"), seed=seed, effects=effects)
    session.start()
    gamma_ref = math.radians(gamma_deg)
    sign = -1.0 if lower else 1.0
    rows, truth = [], []
    last: dict[str, float] = {}
    u1 = 0.0
    stop_at = None
    k = 0
    while True:
        # sensors slower than the tick (oil temperature) give None between samples: hold the last
        last.update({c: v for c, v in session.readings.items() if v is not None})
        r = last
        t = session.t
        th1, th2, pitch = r["theta1"], r["theta2"], r["pitch"]
        rows.append([t] + [r[c] for c in COLUMNS])
        truth.append(session.plant.inputs.payload_kg)
        passed = (th1 <= math.radians(stop)) if lower else (th1 >= math.radians(stop))
        if stop_at is None and (passed or t > max_s):
            stop_at = t
        if stop_at is not None and t >= stop_at + hold_s:
            break
        if stop_at is not None:
            u1 = 0.0
        elif t >= 1.0:
            u1 = sign * joy * min(1.0, (t - 1.0) / 0.5)
        e = gamma_ref - (th1 + th2 - math.pi / 2 + pitch)
        u2 = 0.0
        if abs(e) > TILT_DEADBAND:
            u2 = (DEAD_ZONE[1] if e > 0 else DEAD_ZONE[0]) + TILT_GAIN * e
        k += 1
        session.tick(k, u1, max(-1.0, min(1.0, u2)))
    a = np.array(rows, dtype=float)
    data = {"t": a[:, 0], **{c: a[:, j + 1] for j, c in enumerate(COLUMNS)}, "payload_kg": np.array(truth)}
    return Run(file, role, float(payload_kg), data)


# (payload / FS, joystick, world tool angle deg, lowering)
CALIBRATION = [(0.0, 1.0, 0, False), (0.9, 1.0, 0, False), (0.5, 0.7, -10, False), (0.0, 0.7, 15, False),
               (0.9, 0.8, -10, False), (0.3, 1.0, 15, False), (0.0, 0.8, 0, True), (0.7, 0.8, 0, True)]
LIFTS = [(0.25, 0.6, -15), (0.6, 1.0, 20), (0.85, 0.75, 5), (0.1, 0.9, -10), (0.75, 0.7, 15), (0.45, 1.0, 20)]
LOWERINGS = [(0.2, 1.0, 0), (0.55, 0.7, 10), (0.95, 0.85, 5)]  # high up a tool angle below ~0 hits the tilt stop
SLOPES = [(0.4, 1.0, 0, 6.0, 0.0), (0.8, 0.8, 5, -5.0, 3.0), (0.15, 0.9, -5, 4.0, -3.0)]  # + pitch, roll deg
MACHINES = [("RL-80", "bucket-200"), ("RL-60", "pallet-fork")]


def acceptance_runs(cfg, seed: int = 0) -> list[Run]:
    """The acceptance plan: calibration session, test lifts, lowerings and lifts on a slope."""
    fs = cfg.full_scale_kg
    runs = [sim_run(cfg, f"cal-{i:02d}.csv", "calibration", round(f * fs), joy=j, gamma_deg=g, lower=lo, seed=seed + i)
            for i, (f, j, g, lo) in enumerate(CALIBRATION)]
    runs += [sim_run(cfg, f"lift-{i:02d}.csv", "test", round(f * fs), joy=j, gamma_deg=g, seed=seed + 100 + i)
             for i, (f, j, g) in enumerate(LIFTS)]
    runs += [sim_run(cfg, f"lower-{i:02d}.csv", "test", round(f * fs), joy=j, gamma_deg=g, lower=True, seed=seed + 200 + i)
             for i, (f, j, g) in enumerate(LOWERINGS)]
    runs += [sim_run(cfg, f"slope-{i:02d}.csv", "test", round(f * fs), joy=j, gamma_deg=g, pitch_deg=p, roll_deg=r,
                     seed=seed + 300 + i) for i, (f, j, g, p, r) in enumerate(SLOPES)]
    return runs


if __name__ == "__main__":  # python -m tests.payload.sim_data OUT [LOADER IMPLEMENT]: the acceptance data set
    import sys

    from felfw.config import load_config
    from felfw.dataset import write_dataset

    args = sys.argv[1:]
    out = args[0]
    loader, implement = (args[1], args[2]) if len(args) >= 3 else ("RL-80", "bucket-200")
    write_dataset(out, loader, implement, acceptance_runs(load_config(loader, implement)))
