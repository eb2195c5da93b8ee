"""Cylinder friction: Coulomb, viscous and pressure-dependent seal friction, each switchable.

F = -(Fc + F0 + k (pa + pb)) tanh(v / v0) - b v   [N, along the rod, + = extending]

tanh gives a smooth zero crossing (no stiction state to integrate, and a force that is exactly
zero at rest, so static pressures carry the load alone).
"""

from __future__ import annotations

import math

from sim.params import CylinderFriction, FrictionParams, OilTemperatureEffect


class CylinderFrictionModel:
    def __init__(self, p: CylinderFriction, switches: FrictionParams) -> None:
        self.coulomb = p.coulomb_N if switches.coulomb else 0.0
        self.viscous = p.viscous_N_s_per_m if switches.viscous else 0.0
        self.seal_f0 = p.seal_F0_N if switches.seal else 0.0
        self.seal_k = p.seal_k_m2 if switches.seal else 0.0
        self.v0 = switches.zero_crossing_m_per_s

    def force(self, v: float, pa_plus_pb: float, viscous_scale: float = 1.0) -> tuple[float, float]:
        """(F, dF/dv) at rod speed v (m/s) with chamber pressures summing to pa_plus_pb (Pa)."""
        t = math.tanh(v / self.v0)
        dry = self.coulomb + self.seal_f0 + self.seal_k * pa_plus_pb
        b = self.viscous * viscous_scale
        return -dry * t - b * v, -dry * (1.0 - t * t) / self.v0 - b


def viscous_scale(effect: OilTemperatureEffect, temperature_degC: float) -> float:
    """Hidden effect: thicker oil when cold (factor on the viscous friction)."""
    if not effect.enabled:
        return 1.0
    return math.exp(-effect.per_degC * (temperature_degC - effect.reference_degC))
