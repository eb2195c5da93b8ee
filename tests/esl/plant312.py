"""A tiny closed-loop harness over the first-order tilt model of eq. 3.12 (no simulator).

Seen from the implement angle, eq. 3.12 mapped through h2 is

    d(gamma)/dt = theta1_dot(t) + b_dir Psi(spool),   d(spool)/dt = (u2 - spool) / tau

with b_dir the true tilt rate at full opening (tilt in / tilt out differ), Psi the dead zone of
Fig. 3.1 and the force-rate term of 3.12 folded into b. The controller runs at 100 Hz, the
plant is integrated with 1 ms steps (forward Euler on a 40 ms lag: 2.5 % per step, accurate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from felfw.control.self_levelling import ModeSchedule, SelfLevelling
from felfw.control.valve import TiltValveMap

ARM_M_PER_RAD = 0.38  # |dl2/dtheta2| of RL-80 near level, m/rad
DEAD_ZONE = (-0.27, 0.22)


@dataclass
class Plant312:
    rate_in: float = 0.25  # rad/s of theta2 at full tilt-in opening (true)
    rate_out: float = 0.60  # rad/s at full tilt-out opening (true)
    tau: float = 0.04  # spool time constant, s
    dead_zone: tuple[float, float] = DEAD_ZONE
    gamma: float = 0.0
    spool: float = 0.0
    gain: Callable[[float], float] = lambda t: 1.0  # time-varying factor on both rates (gain drift)
    t: float = 0.0

    def opening(self) -> float:
        bl, br = self.dead_zone
        u = self.spool
        if u > br:
            return min(1.0, (u - br) / (1 - br))
        if u < bl:
            return max(-1.0, (u - bl) / (1 + bl))
        return 0.0

    def advance(self, u2: float, theta1_dot: float, dt: float, substep: float = 0.001) -> None:
        n = max(1, int(round(dt / substep)))
        h = dt / n
        u2 = min(1.0, max(-1.0, u2))
        for _ in range(n):
            self.spool += h * (u2 - self.spool) / self.tau
            v = self.opening()
            self.gamma += h * (theta1_dot + self.gain(self.t) * (self.rate_in if v >= 0 else self.rate_out) * v)
            self.t += h


def boom_profile(t: float, speed: float, t_on: float = 1.0, t_off: float = 9.0, ramp: float = 0.3) -> float:
    """Boom rate (rad/s): ramp to `speed` (negative = lowering) at t_on, back to 0 at t_off."""
    if t < t_on or t > t_off + ramp:
        return 0.0
    if t < t_on + ramp:
        return speed * (t - t_on) / ramp
    if t > t_off:
        return speed * (1.0 - (t - t_off) / ramp)
    return speed


def nominal_valve(rate_in: float = 0.25, rate_out: float = 0.60, compensate: bool = True) -> TiltValveMap:
    return TiltValveMap(lambda th2: ARM_M_PER_RAD, rate_in * ARM_M_PER_RAD, rate_out * ARM_M_PER_RAD,
                        DEAD_ZONE, compensate_dead_zone=compensate)


@dataclass
class LoopResult:
    t: np.ndarray
    error: np.ndarray  # gamma - gamma_ref, rad (true gamma)
    u2: np.ndarray
    rate: np.ndarray

    def window(self, t0: float, t1: float) -> np.ndarray:
        return self.error[(self.t >= t0) & (self.t <= t1)]


def run_loop(esl: SelfLevelling, plant: Plant312, boom: Callable[[float], float], duration: float = 12.0,
             dt: float = 0.01, noise_rad: float = 0.0, seed: int = 1, joy: Callable[[float], float] = lambda t: 0.0,
             ) -> LoopResult:
    rng = np.random.default_rng(seed)
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    err, u, r = np.zeros(n), np.zeros(n), np.zeros(n)
    u2 = 0.0
    theta1 = math.radians(90.0)
    for k in range(n):
        w = boom(t[k])
        plant.advance(u2, w, dt)
        theta1 += w * dt
        y = plant.gamma + noise_rad * rng.standard_normal()
        u2 = esl.step(y, theta1, math.pi / 2 - theta1 + y, w, True, joy(t[k]))
        err[k] = plant.gamma - esl.gamma_ref
        u[k], r[k] = u2, esl.rate
    return LoopResult(t, err, u, r)


def single(law, valve: TiltValveMap | None = None, dt: float = 0.01) -> SelfLevelling:
    sched = ModeSchedule(lowering=law.name, lifting=law.name, stationary=law.name)
    return SelfLevelling({law.name: law}, sched, valve or nominal_valve(), dt)
