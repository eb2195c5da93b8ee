"""A small quasi-static data-set generator for unit tests of the estimators' algebra.

It is deliberately not the plant simulator (sim/): gravity from loaders.md, a seal friction of a
different form than the estimator's (Coulomb + a fraction of the larger chamber force +
viscous, with a Stribeck-like rise at low speed), per-sensor pressure offsets and noise, and
ramps at the start and end of each motion. The acceptance figures use the simulator's data.
"""

from __future__ import annotations

import math

import numpy as np

from felfw.dataset import Run
from felfw.model import LoaderModel

RATE_HZ = 100.0


def trajectory(speed_deg_s: float, start_deg: float, stop_deg: float, hold_s: float = 1.0, ramp_s: float = 0.5):
    """Boom angle (rad) for a hold, a ramp to constant speed, the move, a ramp down and a hold."""
    span = math.radians(stop_deg - start_deg)
    v = math.radians(speed_deg_s) * np.sign(span)
    move_s = abs(span / v) + ramp_s  # trapezoid: the ramps eat half a ramp each
    dt = 1.0 / RATE_HZ
    t = np.arange(0.0, hold_s + move_s + hold_s, dt)
    tau = np.clip(t - hold_s, 0.0, move_s)
    vel = v * np.clip(np.minimum(tau / ramp_s, (move_s - tau) / ramp_s), 0.0, 1.0)
    vel[(t < hold_s) | (t > hold_s + move_s)] = 0.0
    theta1 = math.radians(start_deg) + np.cumsum(vel) * dt
    return t, theta1, vel


def synthetic_run(
    model: LoaderModel,
    file: str,
    role: str,
    payload_kg: float,
    speed_deg_s: float = 8.0,
    gamma_deg: float = 0.0,
    lower: bool = False,
    pitch_deg: float = 0.0,
    seed: int = 0,
    payload_cog_shift_m: tuple[float, float] = (0.0, 0.0),
    offsets_bar: tuple[float, float, float, float] = (2.0, -1.5, 1.0, -2.0),
    noise_bar: float = 0.5,
    angle_noise_deg: float = 0.03,
    friction: tuple[float, float, float] = (1500.0, 0.05, 3.0e4),
    tilt_b_bar: float = 3.0,
    pressure_floor_bar: float | None = None,
) -> Run:
    """tilt_b_bar: the tilt's b chamber where a holds the tool (e.g. -0.97: cavitating); pressure_floor_bar:
    the transducers' readings saturate there (the bottom of their range), None: they do not."""
    rng = np.random.default_rng(seed)
    a, b = (110.0, 50.0) if lower else (50.0, 110.0)
    t, th1, v1 = trajectory(speed_deg_s, a, b)
    th2 = math.radians(gamma_deg) + math.pi / 2 - th1  # self-levelling holds gamma (3.14)
    pitch = math.radians(pitch_deg)
    imp, boom = model.implement, model.loader.boom
    cx, cy = imp.payload_cog_m[0] + payload_cog_shift_m[0], imp.payload_cog_m[1] + payload_cog_shift_m[1]
    theta0 = np.array([
        imp.mass_kg + payload_kg,
        imp.mass_kg * imp.MX2_m + payload_kg * cx,
        imp.mass_kg * imp.MY2_m + payload_kg * cy,
        boom.mass_kg * (boom.MX1_m + 0.03),  # the real boom is not the CAD boom
        boom.mass_kg * (boom.MY1_m - 0.02),
    ])
    phi = model.dynamics.gravity_regressor(th1, th2, pitch, 0.0)
    g1 = theta0 @ phi
    g2 = theta0[:3] @ phi[:3] - theta0[0] * phi[0]
    lever1 = model.lift.lever(th1)
    p1b = 3.0e5 + (4.0e5 if lower else 0.0) * np.abs(v1) / max(1e-9, np.max(np.abs(v1)))
    fc, mu, visc = friction
    stribeck = 1.0 + 0.5 * np.exp(-np.abs(v1) / math.radians(2.0))
    f_grav = g1 / lever1
    f1 = f_grav + np.tanh(v1 / 1e-3) * (fc * stribeck + mu * np.abs(f_grav)) + visc * lever1 * v1
    lift, tilt = model.lift, model.tilt
    p1a = (f1 + lift.area_b * p1b) / lift.area_a
    fh2 = -g2 / tilt.lever(th2)  # rod-side (a) force that holds the tool, eq. 3.7
    back, back_b = 3.0e5, tilt_b_bar * 1e5
    p2a = np.where(fh2 > 0, (fh2 + tilt.area_b * back_b) / tilt.area_a, back)
    p2b = np.where(fh2 > 0, back_b, (tilt.area_a * back - fh2) / tilt.area_b)
    noise = lambda: rng.normal(0.0, noise_bar * 1e5, len(t))  # noqa: E731
    ang = lambda: rng.normal(0.0, math.radians(angle_noise_deg), len(t))  # noqa: E731
    data = {
        "t": t,
        "theta1": th1 + ang(),
        "theta2": th2 + ang(),
        "p1a": p1a + offsets_bar[0] * 1e5 + noise(),
        "p1b": p1b + offsets_bar[1] * 1e5 + noise(),
        "p2a": p2a + offsets_bar[2] * 1e5 + noise(),
        "p2b": p2b + offsets_bar[3] * 1e5 + noise(),
        "pitch": np.full(len(t), pitch) + rng.normal(0.0, math.radians(0.05), len(t)),
        "payload_kg": np.full(len(t), float(payload_kg)),
    }
    if pressure_floor_bar is not None:
        for c in ("p1a", "p1b", "p2a", "p2b"):
            data[c] = np.maximum(data[c], pressure_floor_bar * 1e5)
    return Run(file, role, float(payload_kg), data)
