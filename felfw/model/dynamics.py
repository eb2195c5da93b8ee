"""Rigid-body dynamics of the 2-DOF loader, eq. 3.15: A(theta) theta'' + C(theta, theta') theta' + G(theta) = tau
(friction is the caller's: the firmware and the plant model it differently).

Gravity G is the thesis's (G = dV/dtheta, loaders.md) with the gravity vector rotated by the
tractor attitude: pitch > 0 means the front of the tractor is up (nose up), which turns every link
by +pitch in the world; roll tips gravity out of the loader plane. In the tractor frame the
in-plane gravity is (gx, gz) = (-g sin pitch, -g cos pitch cos roll) (yaw-pitch-roll order), so a
point mass m at (along, across) of a link at angle a (from the downward vertical) gives
dV/da = m [gz' (along sin a + across cos a) + gx' (along cos a - across sin a)],
gz' = g cos pitch cos roll, gx' = g sin pitch. With pitch = roll = 0 this is exactly G1, G2 of the thesis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from felfw.model._ops import ops
from felfw.model.params import BoomParams, ImplementParams

GRAVITY_M_PER_S2 = 9.81
TOOL_CACHE_SIZE = 8  # payloads whose implement + payload mass properties are kept


@dataclass(frozen=True)
class LinkMass:
    """Mass properties of a link in its own frame: mass M, COG (MX along the link, MY across),
    and ZZ the inertia about the link's own COG."""

    M: float
    MX: float
    MY: float
    ZZ: float


def gravity_components(pitch=0.0, roll=0.0):
    """(gz', gx') in m/s^2: the in-plane gravity the torques use (see the module docstring)."""
    if type(pitch) is float and type(roll) is float:  # the payload regression's every steady tick: no ops() look-up
        return GRAVITY_M_PER_S2 * math.cos(pitch) * math.cos(roll), GRAVITY_M_PER_S2 * math.sin(pitch)
    m = ops(pitch, roll)
    return GRAVITY_M_PER_S2 * m.cos(pitch) * m.cos(roll), GRAVITY_M_PER_S2 * m.sin(pitch)


def point_mass_gravity_torque(mass, along, across, angle, gz, gx):
    """dV/d(angle), N m, of a point mass (kg) at (along, across) m in a link frame at `angle` rad.
    gz, gx from gravity_components()."""
    m = ops(angle)
    return _moment(mass, along, across, m.sin(angle), m.cos(angle), gz, gx)


def _moment(mass, along, across, s, c, gz, gx):
    """point_mass_gravity_torque with the link angle's sine and cosine given."""
    return mass * (gz * (along * s + across * c) + gx * (along * c - across * s))


class LoaderDynamics:
    """A(theta), C(theta, dtheta), G(theta) of eq. 3.15 for one loader and implement; the payload
    (kg) is a point mass at the implement's payload_cog_m, combined with the implement by mass
    weighting (loaders.md "Centres of gravity")."""

    def __init__(self, FM_m: float, boom: BoomParams, implement: ImplementParams) -> None:
        self.FM = FM_m
        self.boom = LinkMass(boom.mass_kg, boom.MX1_m, boom.MY1_m, boom.ZZ1_kgm2)
        self.implement = implement
        # implement + payload by payload: the payload regression asks for 0 and 1 kg in turn
        self._tool_cache: dict[float, LinkMass] = {}
        self._trig_memo = (math.nan, math.nan, math.nan)  # (float theta2, cos, sin): the last one asked for

    def tool_mass(self, payload_kg: float = 0.0) -> LinkMass:
        """Implement plus payload: M2, MX2, MY2 mass-weighted; ZZ2 about the combined COG by the
        parallel-axis theorem, the payload taken as a point mass."""
        cached = self._tool_cache.get(payload_kg)
        if cached is not None:
            return cached
        imp = self.implement
        if payload_kg < 0.0 or not math.isfinite(payload_kg):
            raise ValueError(f"payload_kg = {payload_kg!r}: expected a mass >= 0")
        px, py = imp.payload_cog_m
        M = imp.mass_kg + payload_kg
        MX = (imp.mass_kg * imp.MX2_m + payload_kg * px) / M
        MY = (imp.mass_kg * imp.MY2_m + payload_kg * py) / M
        about_M = imp.ZZ2_kgm2 + imp.mass_kg * (imp.MX2_m**2 + imp.MY2_m**2) + payload_kg * (px * px + py * py)
        tool = LinkMass(M, MX, MY, about_M - M * (MX * MX + MY * MY))
        if len(self._tool_cache) >= TOOL_CACHE_SIZE:  # a simulated payload that changes: bounded
            self._tool_cache.clear()
        self._tool_cache[payload_kg] = tool
        return tool

    # -- eq. 3.15 terms --------------------------------------------------------------------
    def mass_matrix(self, theta2, payload_kg: float = 0.0):
        """(A11, A12, A22) in kg m^2 (A21 = A12), eq. 3.15."""
        c2, s2 = self._cos_sin(theta2)
        return self._inertia(c2, s2, self.tool_mass(payload_kg))

    def coriolis_matrix(self, theta2, dtheta1, dtheta2, payload_kg: float = 0.0):
        """((C11, C12), (C21, C22)) in kg m^2/s, eq. 3.15."""
        c2, s2 = self._cos_sin(theta2)
        h = self._coriolis_h(c2, s2, self.tool_mass(payload_kg))
        return (h * dtheta2, h * (dtheta1 + dtheta2)), (-h * dtheta1, 0.0 * dtheta1)

    def coriolis_torques(self, theta2, dtheta1, dtheta2, payload_kg: float = 0.0):
        """C(theta, dtheta) dtheta, N m."""
        (c11, c12), (c21, _) = self.coriolis_matrix(theta2, dtheta1, dtheta2, payload_kg)
        return c11 * dtheta1 + c12 * dtheta2, c21 * dtheta1

    def inertia_coriolis_torques(self, theta2, dtheta1, dtheta2, ddtheta1, ddtheta2, payloads_kg=(0.0,)):
        """A(theta) theta'' + C(theta, theta') theta', N m, as (D1, D2) for each payload: mass_matrix
        and coriolis_torques' arithmetic, term for term (so bit for bit), with the angle's
        trigonometry once for all payloads (the payload regression asks for 0 and 1 kg)."""
        c2, s2 = self._cos_sin(theta2)
        return [self._inertia_coriolis(c2, s2, self.tool_mass(m), dtheta1, dtheta2, ddtheta1, ddtheta2)
                for m in payloads_kg]

    def gravity(self, theta1, theta2, payload_kg: float = 0.0, pitch=0.0, roll=0.0):
        """(G1, G2), N m: the joint torques the cylinders must give to hold the loader still."""
        gz, gx = gravity_components(pitch, roll)
        return self.gravity_in(theta1, theta2, self.tool_mass(payload_kg), gz, gx)

    def gravity_in(self, theta1, theta2, tool: LinkMass, gz, gx):
        """gravity() for a given implement+payload `tool` and in-plane gravity (gz, gx) from
        gravity_components(): the form for loops that keep those fixed."""
        m = ops(theta1, theta2)
        th12 = theta1 + theta2
        return self._gravity(m.sin(theta1), m.cos(theta1), m.sin(th12), m.cos(th12), tool, gz, gx)

    def boom_gravity_pair(self, theta1, theta2, tool_a: LinkMass, tool_b: LinkMass, gz, gx):
        """(G1 with tool_a, G1 with tool_b), N m: gravity_in(...)[0] of each tool at one pose, bit
        for bit, with the trigonometry and the boom's own term once (the flow limiter's load on
        the boom asks the empty and the full-scale G1 of one pose every lowering tick)."""
        m = math if type(theta1) is float and type(theta2) is float else ops(theta1, theta2)
        th12 = theta1 + theta2
        s1, c1, s12, c12 = m.sin(theta1), m.cos(theta1), m.sin(th12), m.cos(th12)
        b, FM = self.boom, self.FM
        boom = _moment(b.M, b.MX, b.MY, s1, c1, gz, gx)
        # _gravity's G1 = G2 + (the tool at M) + (the boom), summed in that order
        return (_moment(tool_a.M, tool_a.MX, tool_a.MY, s12, c12, gz, gx) + _moment(tool_a.M, FM, 0.0, s1, c1, gz, gx) + boom,
                _moment(tool_b.M, tool_b.MX, tool_b.MY, s12, c12, gz, gx) + _moment(tool_b.M, FM, 0.0, s1, c1, gz, gx) + boom)

    def joint_terms(self, theta1: float, theta2: float, dtheta1: float, dtheta2: float, tool: LinkMass, gz: float, gx: float):
        """Everything eq. 3.15 needs at one state, for float inputs, with one evaluation of the
        trigonometry (the simulator's hot path): (A11, A12, A22, (C dtheta)_1, (C dtheta)_2, G1, G2)."""
        s2, c2 = math.sin(theta2), math.cos(theta2)
        th12 = theta1 + theta2
        A11, A12, A22 = self._inertia(c2, s2, tool)
        h = self._coriolis_h(c2, s2, tool)
        G1, G2 = self._gravity(math.sin(theta1), math.cos(theta1), math.sin(th12), math.cos(th12), tool, gz, gx)
        return A11, A12, A22, h * (dtheta2 * dtheta1 + (dtheta1 + dtheta2) * dtheta2), -h * dtheta1 * dtheta1, G1, G2

    def _cos_sin(self, theta2):
        """(cos, sin) of theta2. The payload regression asks for A and C at one float angle
        four times a tick: the last float's are kept."""
        if type(theta2) is float:
            at, c2, s2 = self._trig_memo
            if theta2 == at:
                return c2, s2
            c2, s2 = math.cos(theta2), math.sin(theta2)
            self._trig_memo = (theta2, c2, s2)
            return c2, s2
        m = ops(theta2)
        return m.cos(theta2), m.sin(theta2)

    def _inertia(self, c2, s2, t: LinkMass):
        b, FM = self.boom, self.FM
        tool_own = t.M * (t.MX * t.MX + t.MY * t.MY) + t.ZZ
        coupling = t.M * FM * (t.MX * c2 - t.MY * s2)
        A11 = t.M * FM * FM + 2.0 * coupling + b.M * (b.MX * b.MX + b.MY * b.MY) + b.ZZ + tool_own
        return A11, tool_own + coupling, tool_own

    def _coriolis_h(self, c2, s2, t: LinkMass):
        return -t.M * self.FM * (t.MY * c2 + t.MX * s2)

    def _gravity(self, s1, c1, s12, c12, tool: LinkMass, gz, gx):
        b = self.boom
        G2 = _moment(tool.M, tool.MX, tool.MY, s12, c12, gz, gx)
        G1 = G2 + _moment(tool.M, self.FM, 0.0, s1, c1, gz, gx) + _moment(b.M, b.MX, b.MY, s1, c1, gz, gx)
        return G1, G2

    def gravity_regressor(self, theta1, theta2, pitch=0.0, roll=0.0):
        """phi of eq. 5.2 with G1 = phi . [M2, M2 MX2, M2 MY2, M1 MX1, M1 MY1]; shape (5,) or (5, n).
        Columns: g FM s1, g s12, g c12, g s1, g c1 (rotated by pitch/roll like gravity())."""
        gz, gx = gravity_components(pitch, roll)
        theta12 = theta1 + theta2
        m1, m12 = (math, math) if type(theta1) is float and type(theta12) is float else (ops(theta1), ops(theta12))
        s1, c1, s12, c12 = m1.sin(theta1), m1.cos(theta1), m12.sin(theta12), m12.cos(theta12)
        # each column is point_mass_gravity_torque of a unit mass, the trigonometry evaluated once
        return np.array(
            [
                _moment(1.0, self.FM, 0.0, s1, c1, gz, gx),
                _moment(1.0, 1.0, 0.0, s12, c12, gz, gx),
                _moment(1.0, 0.0, 1.0, s12, c12, gz, gx),
                _moment(1.0, 1.0, 0.0, s1, c1, gz, gx),
                _moment(1.0, 0.0, 1.0, s1, c1, gz, gx),
            ]
        )

    def gravity_parameters(self, payload_kg: float = 0.0) -> np.ndarray:
        """theta0 of eq. 5.2 for this model: [M2, M2 MX2, M2 MY2, M1 MX1, M1 MY1]."""
        b, t = self.boom, self.tool_mass(payload_kg)
        return np.array([t.M, t.M * t.MX, t.M * t.MY, b.M * b.MX, b.M * b.MY])

    # -- one sample in floats (the online payload regression's every steady tick) ------------
    def gravity_regressor_one(self, theta1: float, theta2: float, pitch: float = 0.0, roll: float = 0.0) -> list[float]:
        """gravity_regressor() of one sample as a list of five floats: the same arithmetic in
        the same order (the same bits, tests/perf/test_payload_fast_path.py), without building
        a numpy array of five floats (7-10 % of the payload plugin's cold tick)."""
        gz, gx = gravity_components(pitch, roll)
        theta12 = theta1 + theta2
        s1, c1, s12, c12 = math.sin(theta1), math.cos(theta1), math.sin(theta12), math.cos(theta12)
        return [
            _moment(1.0, self.FM, 0.0, s1, c1, gz, gx),
            _moment(1.0, 1.0, 0.0, s12, c12, gz, gx),
            _moment(1.0, 0.0, 1.0, s12, c12, gz, gx),
            _moment(1.0, 1.0, 0.0, s1, c1, gz, gx),
            _moment(1.0, 0.0, 1.0, s1, c1, gz, gx),
        ]

    def inertia_coriolis_torques_pair(self, theta2, dtheta1, dtheta2, ddtheta1, ddtheta2, payload_a_kg: float,
                                      payload_b_kg: float):
        """inertia_coriolis_torques() for the two payloads as one flat (D1a, D2a, D1b, D2b): the
        same arithmetic term for term, without the loop and the list of tuples."""
        c2, s2 = self._cos_sin(theta2)
        d1a, d2a = self._inertia_coriolis(c2, s2, self.tool_mass(payload_a_kg), dtheta1, dtheta2, ddtheta1, ddtheta2)
        d1b, d2b = self._inertia_coriolis(c2, s2, self.tool_mass(payload_b_kg), dtheta1, dtheta2, ddtheta1, ddtheta2)
        return d1a, d2a, d1b, d2b

    def _inertia_coriolis(self, c2, s2, tool: LinkMass, dtheta1, dtheta2, ddtheta1, ddtheta2):
        """(D1, D2) of one implement+payload, as inertia_coriolis_torques() computes them."""
        a11, a12, a22 = self._inertia(c2, s2, tool)
        h = self._coriolis_h(c2, s2, tool)
        c1 = (h * dtheta2) * dtheta1 + (h * (dtheta1 + dtheta2)) * dtheta2
        return a11 * ddtheta1 + a12 * ddtheta2 + c1, a12 * ddtheta1 + a22 * ddtheta2 + (-h * dtheta1) * dtheta1
