"""The loader plant: 2-DOF mechanics (eq. 3.15) driven by two hydraulic cylinder groups with
per-chamber pressure dynamics (eq. 3.5-3.6), fed by the valve stack of sim/valve.py.

State (SI): theta1, theta2 (rad), w1, w2 (rad/s), p1a, p1b, p2a, p2b (Pa, gauge), spool positions.

Integrator (docs/simulator.md, proved by tests/sim/test_numerics.py): a fixed-step semi-implicit
Euler scheme, h = 2 ms by default (PlantParams.substep_s).
  1. spools: exact solution of the first-order lag over h;
  2. velocities: (A + h D) dw = h (tau - C w - G + F(w)), D = -dF/dw the friction slope, i.e.
     friction implicit (its tanh zero crossing is stiff), the rest explicit;
  3. angles: theta += h w_new (symplectic Euler: the hydraulic spring keeps its energy);
     end stops as inelastic impacts (an impulse through A^-1 that zeroes the joint velocity);
  4. pressures: p += h beta/V (q(p) - dV/dt) with the orifice flow linearised in its own chamber
     pressure and taken implicitly, p_new = p + h beta/V (q - dV/dt) / (1 - h beta/V dq/dp),
     because beta/V dq/dp reaches ~10^4 1/s near zero pressure drop; dV/dt uses w_new.
  5. a cavitation floor (0 Pa gauge) and port reliefs at the relief pressure clamp the chambers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from felfw.model import LoaderModel, point_mass_gravity_torque
from felfw.model.dynamics import gravity_components
from sim.friction import CylinderFrictionModel, viscous_scale
from sim.hydraulics import HydraulicsParams
from sim.params import PlantParams
from sim.valve import Spool, ValveStack

P_FLOOR_PA = 0.0  # cavitation: a chamber cannot pull below ~atmospheric


def _clamp_pressure(p: float, p_max: float) -> float:
    """Cavitation floor and port relief."""
    if p < P_FLOOR_PA:
        return P_FLOOR_PA
    if p > p_max:
        return p_max
    return p


@dataclass
class PlantInputs:
    """What the outside world sets, held constant over one advance()."""

    u1: float = 0.0  # lift section command, normalised current
    u2: float = 0.0  # tilt section command
    rpm: float = 1500.0  # engine speed
    pitch: float = 0.0  # tractor pitch, rad, nose up > 0
    roll: float = 0.0  # tractor roll, rad
    temperature: float = 40.0  # oil, degC
    payload_kg: float = 0.0


class LoaderPlant:
    def __init__(self, model: LoaderModel, hydraulics: HydraulicsParams, params: PlantParams | None = None) -> None:
        self.model = model
        self.hyd = hydraulics
        self.params = params = params or PlantParams()
        self.valve = ValveStack(hydraulics)
        self.spool1 = Spool(hydraulics)
        self.spool2 = Spool(hydraulics)
        self.friction1 = CylinderFrictionModel(params.friction.lift, params.friction)
        self.friction2 = CylinderFrictionModel(params.friction.tilt, params.friction)
        self.inputs = PlantInputs()
        self.h = params.substep_s
        self.beta = hydraulics.bulk_modulus
        lift, tilt = model.lift, model.tilt
        self._lift, self._tilt = lift, tilt
        self._dyn = model.dynamics
        self.extra = params.boom_extra_mass if params.boom_extra_mass.enabled else None
        self.lo1, self.hi1 = model.boom_range
        self.lo2, self.hi2 = model.tool_range
        self._p_max = hydraulics.p_relief  # port reliefs at the relief setting
        self._v_floor = (0.1 * lift.dead_volume + 1e-7, 0.1 * tilt.dead_volume + 1e-7)
        self.t = 0.0
        self.theta1 = self.theta2 = self.w1 = self.w2 = 0.0
        self.p1a = self.p1b = self.p2a = self.p2b = hydraulics.p_tank
        self._gz, self._gx = gravity_components(0.0, 0.0)
        self._attitude = (0.0, 0.0)
        self._temp = None
        self._vscale = 1.0
        self.reset(0.5 * (self.lo1 + self.hi1), 0.0)

    @classmethod
    def from_config(cls, cfg, params: PlantParams | None = None) -> "LoaderPlant":
        """From a MachineConfig (felfw.config.load_config)."""
        return cls(LoaderModel.from_config(cfg), HydraulicsParams.from_section(cfg.section_dict("hydraulics")), params)

    # -- set-up ---------------------------------------------------------------------------
    def reset(self, theta1: float, theta2: float, payload_kg: float = 0.0, pitch: float = 0.0, roll: float = 0.0) -> None:
        """Put the loader at rest at (theta1, theta2) with the pressures that hold it statically:
        the low side of each cylinder at tank pressure, the other carrying the gravity torque."""
        self.theta1 = min(max(theta1, self.lo1), self.hi1)
        self.theta2 = min(max(theta2, self.lo2), self.hi2)
        self.w1 = self.w2 = 0.0
        self.spool1.position = self.spool2.position = 0.0
        self.inputs.payload_kg, self.inputs.pitch, self.inputs.roll = payload_kg, pitch, roll
        self._update_environment()
        r1, r2 = self._mechanics(self.theta1, self.theta2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[:2]
        G1, G2 = -r1, -r2  # at rest with no pressure the residual torque is gravity alone
        pt, lift, tilt = self.hyd.p_tank, self._lift, self._tilt
        F1 = G1 / lift.lever(self.theta1)  # extending force the lift group must give
        F2 = G2 / tilt.lever(self.theta2)
        if F1 >= 0.0:
            self.p1a, self.p1b = (F1 + pt * lift.area_b) / lift.area_a, pt
        else:
            self.p1a, self.p1b = pt, (pt * lift.area_a - F1) / lift.area_b
        # tilt: extending force = p2b A2b - p2a A2a (piston side b)
        if F2 >= 0.0:
            self.p2a, self.p2b = pt, (F2 + pt * tilt.area_a) / tilt.area_b
        else:
            self.p2a, self.p2b = (pt * tilt.area_b - F2) / tilt.area_a, pt
        self.t = 0.0

    def _update_environment(self) -> None:
        inp = self.inputs
        if (inp.pitch, inp.roll) != self._attitude:
            self._attitude = (inp.pitch, inp.roll)
            self._gz, self._gx = gravity_components(inp.pitch, inp.roll)
        if inp.temperature != self._temp:
            self._temp = inp.temperature
            self._vscale = viscous_scale(self.params.oil_temperature, inp.temperature)

    # -- the shared physics ------------------------------------------------------------------
    def _mechanics(self, th1, th2, w1, w2, p1a, p1b, p2a, p2b):
        """Joint-space terms: residual torques r = tau + tau_friction - C w - G, friction slopes
        D = -d tau_friction / dw (>= 0), the mass matrix, lengths, lever arms and rod speeds."""
        lift, tilt = self._lift, self._tilt
        l1, L1 = lift.length_and_lever(th1)
        l2, L2 = tilt.length_and_lever(th2)
        v1, v2 = L1 * w1, L2 * w2
        F1 = p1a * lift.area_a - p1b * lift.area_b
        F2 = p2b * tilt.area_b - p2a * tilt.area_a
        f1, df1 = self.friction1.force(v1, p1a + p1b, self._vscale)
        f2, df2 = self.friction2.force(v2, p2a + p2b, self._vscale)
        dyn = self._dyn
        A11, A12, A22, cw1, cw2, G1, G2 = dyn.joint_terms(th1, th2, w1, w2, dyn.tool_mass(self.inputs.payload_kg), self._gz, self._gx)
        e = self.extra
        if e is not None:
            along = e.along_m + e.along_per_m_x1 * (l1 - lift.length_retracted)
            A11 += e.mass_kg * (along * along + e.across_m * e.across_m)
            G1 += point_mass_gravity_torque(e.mass_kg, along, e.across_m, th1, self._gz, self._gx)
        r1 = (F1 + f1) * L1 - cw1 - G1
        r2 = (F2 + f2) * L2 - cw2 - G2
        return r1, r2, -df1 * L1 * L1, -df2 * L2 * L2, A11, A12, A22, l1, L1, l2, L2, v1, v2

    def _chambers(self, l1, l2, v1, v2):
        """Chamber volumes V (m^3) and their rates dV/dt (m^3/s), thesis order 1a, 1b, 2a, 2b."""
        lift, tilt = self._lift, self._tilt
        x1, x2 = l1 - lift.length_retracted, l2 - tilt.length_retracted
        V1a = lift.dead_volume + lift.area_a * x1
        V1b = lift.dead_volume + lift.area_b * (lift.stroke - x1)
        V2a = tilt.dead_volume + tilt.area_a * (tilt.stroke - x2)  # rod side
        V2b = tilt.dead_volume + tilt.area_b * x2  # piston side
        # without end stops a cylinder could pass its stroke: keep a sliver of volume
        f1, f2 = self._v_floor
        if V1a < f1:
            V1a = f1
        if V1b < f1:
            V1b = f1
        if V2a < f2:
            V2a = f2
        if V2b < f2:
            V2b = f2
        return V1a, V1b, V2a, V2b, lift.area_a * v1, -lift.area_b * v1, -tilt.area_a * v2, tilt.area_b * v2

    # -- integration -----------------------------------------------------------------------
    def advance(self, duration: float) -> None:
        """Integrate the plant over `duration` seconds with the current inputs held."""
        n = max(1, int(round(duration / self.h)))
        h = duration / n
        self._update_environment()
        q_pump = self.hyd.pump_flow(self.inputs.rpm)
        u1, u2 = self.spool1.clamp(self.inputs.u1), self.spool2.clamp(self.inputs.u2)
        alpha = self.spool1.gain(h)
        for _ in range(n):
            self._step(h, q_pump, u1, u2, alpha)
        self.t += duration

    def _step(self, h: float, q_pump: float, u1: float, u2: float, alpha: float) -> None:
        sp1, sp2 = self.spool1, self.spool2
        sp1.position += (u1 - sp1.position) * alpha
        sp2.position += (u2 - sp2.position) * alpha
        S1, S2 = sp1.opening(), sp2.opening()
        th1, th2, p1a, p1b, p2a, p2b = self.theta1, self.theta2, self.p1a, self.p1b, self.p2a, self.p2b
        r1, r2, D1, D2, A11, A12, A22, l1, L1, l2, L2, _, _ = self._mechanics(th1, th2, self.w1, self.w2, p1a, p1b, p2a, p2b)
        # (A + h D) dw = h r
        M11, M22 = A11 + h * D1, A22 + h * D2
        det = M11 * M22 - A12 * A12
        w1 = self.w1 + h * (M22 * r1 - A12 * r2) / det
        w2 = self.w2 + h * (M11 * r2 - A12 * r1) / det
        th1n, th2n = th1 + h * w1, th2 + h * w2
        if self.params.end_stops:
            det_a = A11 * A22 - A12 * A12
            if (th1n >= self.hi1 and w1 > 0.0) or (th1n <= self.lo1 and w1 < 0.0):
                # impulse on joint 1 that stops it; A^-1 = [[A22, -A12], [-A12, A11]] / det
                w2 += (-A12 / det_a) * (-w1 / (A22 / det_a))
                w1 = 0.0
                th1n = min(max(th1n, self.lo1), self.hi1)
                th2n = th2 + h * w2
            if (th2n >= self.hi2 and w2 > 0.0) or (th2n <= self.lo2 and w2 < 0.0):
                w1 += (-A12 / det_a) * (-w2 / (A11 / det_a))
                w2 = 0.0
                th2n = min(max(th2n, self.lo2), self.hi2)
                th1n = min(max(th1 + h * w1, self.lo1), self.hi1)
        self.w1, self.w2, self.theta1, self.theta2 = w1, w2, th1n, th2n

        V1a, V1b, V2a, V2b, dV1a, dV1b, dV2a, dV2b = self._chambers(l1, l2, L1 * w1, L2 * w2)
        q1a, q1b, q2a, q2b, g1a, g1b, g2a, g2b = self.valve.flows(S1, S2, p1a, p1b, p2a, p2b, q_pump)
        hb = h * self.beta
        k = hb / V1a
        self.p1a = _clamp_pressure(p1a + k * (q1a - dV1a) / (1.0 - k * g1a), self._p_max)
        k = hb / V1b
        self.p1b = _clamp_pressure(p1b + k * (q1b - dV1b) / (1.0 - k * g1b), self._p_max)
        k = hb / V2a
        self.p2a = _clamp_pressure(p2a + k * (q2a - dV2a) / (1.0 - k * g2a), self._p_max)
        k = hb / V2b
        self.p2b = _clamp_pressure(p2b + k * (q2b - dV2b) / (1.0 - k * g2b), self._p_max)

    # -- the same physics as an ODE, for the fine reference (no end stops) ---------------------
    def derivatives(self, y: np.ndarray) -> np.ndarray:
        """dy/dt for y = (theta1, theta2, w1, w2, p1a, p1b, p2a, p2b, s1, s2) with the current
        inputs; the chamber clamps act as one-sided limits. End stops are not part of it."""
        th1, th2, w1, w2, p1a, p1b, p2a, p2b, s1, s2 = (float(v) for v in y)
        self._update_environment()
        r1, r2, _, _, A11, A12, A22, l1, L1, l2, L2, v1, v2 = self._mechanics(th1, th2, w1, w2, p1a, p1b, p2a, p2b)
        det = A11 * A22 - A12 * A12
        a1 = (A22 * r1 - A12 * r2) / det
        a2 = (A11 * r2 - A12 * r1) / det
        V = self._chambers(l1, l2, v1, v2)
        S1, S2 = self.spool1.opening(s1), self.spool2.opening(s2)
        q = self.valve.flows(S1, S2, p1a, p1b, p2a, p2b, self.hyd.pump_flow(self.inputs.rpm))
        dp = []
        for i, p in enumerate((p1a, p1b, p2a, p2b)):
            rate = self.beta / V[i] * (q[i] - V[4 + i])
            if (p <= P_FLOOR_PA and rate < 0.0) or (p >= self.hyd.p_relief and rate > 0.0):
                rate = 0.0
            dp.append(rate)
        tau = self.hyd.spool_time_constant
        ds1 = (self.spool1.clamp(self.inputs.u1) - s1) / tau
        ds2 = (self.spool2.clamp(self.inputs.u2) - s2) / tau
        return np.array([w1, w2, a1, a2, *dp, ds1, ds2])

    def state(self) -> np.ndarray:
        return np.array(
            [self.theta1, self.theta2, self.w1, self.w2, self.p1a, self.p1b, self.p2a, self.p2b, self.spool1.position, self.spool2.position]
        )

    # -- what the sensors look at ------------------------------------------------------------
    def truth(self) -> dict[str, float]:
        """True values of the measured quantities (SI), named as the signals."""
        lift, tilt, inp = self._lift, self._tilt, self.inputs
        q_pump = self.hyd.pump_flow(inp.rpm)
        q = self.valve.flows(self.spool1.opening(), self.spool2.opening(), self.p1a, self.p1b, self.p2a, self.p2b, q_pump)
        return {
            "theta1": self.theta1,
            "theta2": self.theta2,
            "theta1_dot": self.w1,
            "theta2_dot": self.w2,
            "p1a": self.p1a,
            "p1b": self.p1b,
            "p2a": self.p2a,
            "p2b": self.p2b,
            "ps": self.valve.ps,
            "ppb": self.valve.p_power_beyond,
            "x1": lift.position(self.theta1),
            "x2": tilt.position(self.theta2),
            "gamma": self.model.kinematics.gamma(self.theta1, self.theta2, inp.pitch),
            "pitch": inp.pitch,
            "roll": inp.roll,
            "rpm": inp.rpm,
            "temperature": inp.temperature,
            "payload_kg": inp.payload_kg,
            # valve flows into each chamber and the supply split, m^3/s
            "q1a": q[0],
            "q1b": q[1],
            "q2a": q[2],
            "q2b": q[3],
            "q_pump": q_pump,
            "q_lift_supply": self.valve.q_lift_supply,
            "q_tilt_supply": self.valve.q_tilt_supply,
            "tilt_starved": float(self.valve.tilt_starved),
        }
