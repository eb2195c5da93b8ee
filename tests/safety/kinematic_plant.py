"""A flow-sharing model of the loader for the pure limiter's tests: the pump feeds the lift
section first (pressure-compensated: flow proportional to its opening, Table 4.1 coefficient at
the compensator margin), the tilt gets what is left (loaders.md "Hydraulics"); both joints move
at the rate their inflow fills the filling chamber (no cavitation, no inertia), spools follow
with the configured lag. A proportional self-levelling law with the boom-rate feed-forward of
eq. 4.1 drives the tilt. Lowering only (the case of thesis 4.2). SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from felfw.config import load_config
from felfw.model import LoaderModel

DEG = math.pi / 180.0


@dataclass
class FlowSharingLoader:
    loader: str = "RL-80"
    implement: str = "bucket-200"
    dt: float = 0.01
    k_esl: float = 4.0  # 1/s, levelling gain
    ki_esl: float = 8.0  # 1/s^2, its integral (a persistent lag pushes the tilt to full opening)
    noise_deg: float = 0.0  # white noise on the angle readings
    seed: int = 0
    theta1: float = 120.0 * DEG
    gamma_ref: float = 0.0
    rng: np.random.Generator = field(init=False)

    def __post_init__(self) -> None:
        cfg = load_config(self.loader, self.implement)
        self.model = LoaderModel.from_config(cfg)
        h = cfg.hydraulics
        c = h.orifice_coefficients_m3_per_s_sqrtPa
        margin = h.inlet_compensator_margin_bar * 1e5
        self.q1_full = c.supply_to_b * math.sqrt(margin)  # lift lowering: supply to the rod side
        self.q2_full = c.supply_to_a * math.sqrt(margin)  # tilt in: supply to the tilt's rod side
        self.margin = margin
        self.dead_zone = tuple(h.dead_zone_normalised_current)
        self.displacement = h.pump_displacement_cm3_per_rev * 1e-6
        self.tau = h.spool_time_constant_s
        self.theta2 = self.model.kinematics.theta2_for_gamma(self.gamma_ref, self.theta1)
        self.s1 = self.s2 = 0.0  # spool positions (normalised current they follow)
        self.theta1_dot = 0.0
        self.u2 = 0.0
        self.integral = 0.0  # rad/s
        self.supply_margin = self.margin  # Pa: supply pressure over the tilt's load
        self.rng = np.random.default_rng(self.seed)

    def opening(self, u: float) -> float:
        bl, br = self.dead_zone
        return max(0.0, (u - br) / (1 - br)) if u > 0 else -max(0.0, (u - bl) / (-1 - bl)) if u < 0 else 0.0

    @property
    def gamma(self) -> float:
        return self.model.kinematics.gamma(self.theta1, self.theta2)

    def readings(self) -> tuple[float, float]:
        n = self.noise_deg * DEG
        return self.theta1 + n * self.rng.standard_normal(), self.theta2 + n * self.rng.standard_normal()

    def esl(self) -> float:
        """The tilt command: feed-forward of the boom rate (4.1) plus a PI law on gamma whose
        integral stops at full opening (anti-windup)."""
        arm2 = abs(self.model.tilt.lever(self.theta2))
        e = self.gamma_ref - self.gamma
        rate = -self.theta1_dot + self.k_esl * e + self.integral  # rad/s, + tilt in
        opening = rate * self.model.tilt.area_a * arm2 / self.q2_full
        if opening < 1.0 or e < 0.0:
            self.integral += self.ki_esl * e * self.dt
        br = self.dead_zone[1]
        return min(1.0, br + (1 - br) * opening) if opening > 0 else 0.0

    def step(self, u1: float, rpm: float) -> None:
        a = 1.0 - math.exp(-self.dt / self.tau)
        self.u2 = self.esl()
        self.s1 += (u1 - self.s1) * a
        self.s2 += (self.u2 - self.s2) * a
        pump = self.displacement * rpm / 60.0
        q1 = min(max(0.0, -self.opening(self.s1)) * self.q1_full, pump)  # lowering only
        q2_open = max(0.0, self.opening(self.s2)) * self.q2_full
        q2 = min(q2_open, pump - q1)
        # a starved tilt passes the pump's leftover: the pressure drop across its opening sinks
        # below the compensator margin by the orifice law, dp = margin (q / q_open)^2
        self.supply_margin = self.margin * (q2 / q2_open) ** 2 if q2 < q2_open else self.margin
        lift, tilt = self.model.lift, self.model.tilt
        self.theta1_dot = -q1 / (lift.area_b * lift.lever(self.theta1))
        theta2_dot = q2 / (tilt.area_a * abs(tilt.lever(self.theta2)))
        self.theta1 = max(self.model.boom_range[0], self.theta1 + self.theta1_dot * self.dt)
        self.theta2 = min(self.model.tool_range[1], self.theta2 + theta2_dot * self.dt)

    def pressures(self) -> tuple[float, float, float, float, float]:
        """(ps, p1a, p1b, p2a, p2b), Pa: only the supply's margin over the tilt's load means
        something here (the loads are taken as 0 gauge)."""
        return (self.supply_margin, 0.0, 0.0, 0.0, 0.0)

    def saturation_command(self, rpm: float) -> float:
        """The lowering command at which lift plus levelling tilt use exactly the pump flow now."""
        r_ref = self.model.geometry.required_flow_ratio(self.theta1, self.theta2)
        # the tilt's flow per lift flow is r_ref (4.4); the lift's flow is its opening x q1_full
        opening = self.displacement * rpm / 60.0 / (self.q1_full * (1.0 + r_ref))
        bl = self.dead_zone[0]
        return bl + (-1 - bl) * min(1.0, opening)
