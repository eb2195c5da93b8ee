"""The lift section's metering: the cylinder speed a spool opening gives, from the orifice
equations (thesis eq. 3.1-3.4, Table 4.1 coefficients) and the config. No I/O.

Two paths pass the same opening S (Fig. 3.1):

- meter-in: the supply fills one chamber. The inlet compensator holds the margin across the
  lift's orifice (it is the priority section), so the inflow is c_in |S| sqrt(margin),
  capped by the pump flow when the engine is slow;
- meter-out: the other chamber drains to tank, q = c_out |S| sqrt(p_out - p_tank).

At any instant the draining chamber's outflow is its area times the cylinder speed (the oil
spring of the draining side aside). Lowering drains the piston side at a high, well-measured
pressure, so the meter-out equation gives the speed whether the load pulls or not; a pulling
load (a full bucket) drains faster than the supply fills the rod side, which cavitates, and
then only this path knows the speed. Lifting drains the rod side at a few bar, where the
sensor's accuracy (4 bar, loaders.json) swamps sqrt(p_out), so the compensated inflow gives
the speed there. SI units: m^2, m^3/(s sqrt(Pa)), Pa, m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from felfw.control.operating_point import ValveStack
from felfw.control.valve import spool_opening


@dataclass(frozen=True)
class LiftMetering:
    area_a: float  # m^2, chamber a (piston side) of all lift cylinders: fills when lifting
    area_b: float  # m^2, chamber b (rod side): fills when lowering
    supply_to_a: float  # m^3/(s sqrt(Pa)) at full opening
    b_to_tank: float
    supply_to_b: float
    a_to_tank: float
    margin: float  # Pa: the inlet compensator's margin
    tank: float  # Pa
    dead_zone: tuple[float, float]  # normalised current (bl, br) of Fig. 3.1
    spool_time_constant: float  # s
    bulk_modulus: float = math.inf  # Pa; inf: no oil spring (the speed is the flow's alone)

    @classmethod
    def from_stack(cls, stack: ValveStack, lift) -> "LiftMetering":
        """stack: the config's hydraulics in SI; lift: the lift CylinderGeometry (felfw.model)."""
        return cls(lift.area_a, lift.area_b, stack.supply_to_a, stack.b_to_tank, stack.supply_to_b, stack.a_to_tank,
                   stack.margin, stack.tank_pressure, stack.dead_zone, stack.spool_time_constant, stack.bulk_modulus)

    @classmethod
    def from_config(cls, cfg, lift) -> "LiftMetering":
        """cfg: the merged machine config; lift: its lift CylinderGeometry (felfw.model)."""
        return cls.from_stack(ValveStack.from_section(cfg.section_dict("hydraulics")), lift)

    def calibrated(self, calibration) -> "LiftMetering":
        """The metering with the dealer's flow gains of the lift's paths (calibration section
        lift_a_to_tank_gain, lift_supply_to_b_gain, lift_supply_to_a_gain; sim.dealer with
        felfw.control.valve_flow_calibration): each scales its orifice's coefficient (+-20 %
        per path on a real valve, issue 14). The drain b -> tank is not measured: the config's."""
        g = {k: float(getattr(calibration, f"lift_{k}_gain", 1.0)) for k in ("a_to_tank", "supply_to_b", "supply_to_a")}
        if all(v == 1.0 for v in g.values()):
            return self
        return replace(self, a_to_tank=self.a_to_tank * g["a_to_tank"], supply_to_b=self.supply_to_b * g["supply_to_b"],
                       supply_to_a=self.supply_to_a * g["supply_to_a"])

    def opening(self, spool: float) -> float:
        """Signed opening S (-1..1) at the normalised spool position (Fig. 3.1)."""
        return spool_opening(spool, *self.dead_zone)

    def inflow(self, S: float, q_pump: float = math.inf) -> float:
        """m^3/s the supply gives the filling chamber at opening S (>= 0): eq. 3.1 / 3.3 with the
        compensated drop, at most the pump's flow."""
        c = self.supply_to_a if S > 0.0 else self.supply_to_b
        q = c * abs(S) * math.sqrt(self.margin)
        return q_pump if q_pump < q else q  # min(q, q_pump), the same value (felfw.control.valve)

    def supply_fed_speed(self, S: float, q_pump: float = math.inf) -> float:
        """Signed x1' (m/s, + = extending, lifting) when the inflow sets the speed."""
        if S == 0.0:
            return 0.0
        return self.inflow(S, q_pump) / self.area_a if S > 0.0 else -self.inflow(S, q_pump) / self.area_b

    def drained_speed(self, S: float, p_out: float) -> float:
        """Signed x1' (m/s) that the meter-out orifice lets through at the draining chamber's
        pressure p_out (Pa): eq. 3.2 / 3.4."""
        if S == 0.0 or not p_out > self.tank:
            return 0.0
        if S > 0.0:
            return self.b_to_tank * S * math.sqrt(p_out - self.tank) / self.area_b
        return self.a_to_tank * S * math.sqrt(p_out - self.tank) / self.area_a

    def compression_speed(self, p1a_dot: float, volume_a: float) -> float:
        """The part of x1' (m/s) that the oil spring of chamber a takes while its pressure
        changes at p1a_dot (Pa/s) in volume_a (m^3): the continuity equation of the chamber
        (eq. 3.5), A_a x1' = q_a - (V_a / beta) dp1a/dt, whose q_a the orifices give. When a
        burst starts, p1a falls and the compressed oil leaves before the boom moves; when the
        boom's inertia then runs into the restriction, p1a climbs and the boom falls faster
        than the drain passes."""
        return -volume_a * p1a_dot / (self.bulk_modulus * self.area_a)

    def speed(self, S: float, p1a: float | None, q_pump: float = math.inf) -> float:
        """The best estimate of x1' (m/s) at opening S: lowering from the piston side's drain at
        p1a (Pa) when it is measured, else (and when lifting) from the inflow."""
        if S < 0.0 and p1a is not None:
            return self.drained_speed(S, p1a)
        return self.supply_fed_speed(S, q_pump)


__all__ = ["LiftMetering"]
