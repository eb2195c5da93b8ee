"""What payload estimation needs from the loader model (felfw.model), arranged as regressors:
joint torques from the cylinder pressures and the gravity columns of eq. 5.1-5.2, in the world
frame of a tilted tractor (pitch > 0 nose up, roll: felfw.model.dynamics).

Numpy-vectorised: arrays for offline runs, floats online. Angles in rad, pressures in Pa,
torques in N m, masses in kg, lengths in m.
"""

from __future__ import annotations

import numpy as np

from felfw.model import LoaderModel


class GravityWeights:
    """A fixed weighting w of the five gravity columns phi of eq. 5.2: the torque w . phi."""

    def __init__(self, weights) -> None:
        self.array = np.array(weights, dtype=float)
        self._floats = tuple(self.array.tolist())

    def of(self, phi):
        """w . phi, N m (or N m/kg), of gravity_columns' phi: a float for one sample's (shape
        (5,)), else an array. One sample in floats, summed left to right as numpy's dot of five
        elements sums them (the same bits, tests/perf/test_payload_fast_path.py): `@` on five
        elements costs ~1 us. The online regression's list of floats (gravity_columns_one) takes
        all four weightings in one call instead (PayloadRegressors.gravity_weightings)."""
        if phi.ndim != 1:
            return self.array @ phi
        return _weigh((self._floats,), phi.tolist())[0]


def _weigh(weightings, phi) -> list[float]:
    """w . phi for each w of weightings, five floats each as phi, left to right from +0.0 as
    numpy's dot sums them: the sign of a zero too. One call for the online regression's four
    (phi unpacked once, no call or comprehension per weighting: each is cold in the 100 Hz loop)."""
    p0, p1, p2, p3, p4 = phi
    out = []
    for w0, w1, w2, w3, w4 in weightings:
        out.append(0.0 + w0 * p0 + w1 * p1 + w2 * p2 + w3 * p3 + w4 * p4)
    return out


class PayloadRegressors:
    """Torques and gravity regressors of one loader + implement, with the payload as a point
    mass at the implement's payload_cog_m (loaders.md "Centres of gravity")."""

    def __init__(self, model: LoaderModel, relief_pressure_Pa: float | None = None,
                 pressure_floor_Pa: float | None = None, pressure_noise_Pa: float | None = None) -> None:
        self.model = model
        # the relief valve's setting (the config's hydraulics.relief_pressure_bar), Pa: samples
        # at relief are kept out of the steady ones (felfw.estimation.motion.at_relief); None: not known
        self.relief_pressure_Pa = relief_pressure_Pa
        # the bottom of the cylinder pressure transducers' range (sensors.cylinder_pressures.range_bar),
        # Pa: a reading there is saturated (felfw.estimation.quasi_static.read_pressure); None: not known
        self.pressure_floor_Pa = pressure_floor_Pa
        # their noise (sensors.cylinder_pressures.noise_std_bar), Pa: what a clipped reading at the
        # floor stands for (quasi_static.clipped_reading_Pa); None: the reference transducers' 0.5 bar
        self.pressure_noise_Pa = pressure_noise_Pa
        imp = model.implement
        self.lift = model.lift
        self.tilt = model.tilt
        self.full_scale_kg = float(model.full_scale_kg)
        self.tool_mass_kg = imp.mass_kg
        cx, cy = imp.payload_cog_m
        # eq. 5.2 parameter vectors [M2, M2 MX2, M2 MY2, M1 MX1, M1 MY1] of a 1 kg payload and of the empty tool
        self._per_kg = GravityWeights([1.0, cx, cy, 0.0, 0.0])
        self._tool = GravityWeights([imp.mass_kg, imp.mass_kg * imp.MX2_m, imp.mass_kg * imp.MY2_m, 0.0, 0.0])
        # the same for G2 (the tool's moment about M): no FM term
        self._per_kg_tool = GravityWeights([0.0, cx, cy, 0.0, 0.0])
        self._tool_tool = GravityWeights([0.0, imp.mass_kg * imp.MX2_m, imp.mass_kg * imp.MY2_m, 0.0, 0.0])
        self._one_sample = tuple(w._floats for w in (self._tool, self._per_kg, self._tool_tool, self._per_kg_tool))
        # the extending force of 1 Pa in each chamber, N/Pa (eq. 3.7's areas, signed: minus where
        # the chamber shortens its cylinder): a joint torque's slope in that chamber's pressure is
        # this times its cylinder's lever (lift_torque_and_arm)
        self.force_per_Pa = {"p1a": self.lift.extending_force(1.0, 0.0), "p1b": self.lift.extending_force(0.0, 1.0),
                             "p2a": self.tilt.extending_force(1.0, 0.0), "p2b": self.tilt.extending_force(0.0, 1.0)}
        # gravity_columns of one sample as a list of five floats (the online regression's every
        # steady tick): the model's own, bound here so the tick makes no call on the way to it
        self.gravity_columns_one = model.dynamics.gravity_regressor_one

    @classmethod
    def from_config(cls, cfg) -> "PayloadRegressors":
        pressures = cfg.sensors.cylinder_pressures
        return cls(LoaderModel.from_config(cfg), float(cfg.hydraulics.relief_pressure_bar) * 1e5,
                   float(pressures.range_bar[0]) * 1e5, float(pressures.noise_std_bar) * 1e5)

    # -- cylinders -------------------------------------------------------------------------
    def lift_lever_arm(self, theta1):
        """dl1/dtheta1 (m/rad, > 0)."""
        return self.lift.lever(theta1)

    def tilt_lever_arm(self, theta2):
        """|dl2/dtheta2| (m/rad)."""
        return -self.tilt.lever(theta2)

    def lift_torque(self, theta1, p1a, p1b):
        """tau1 from the lift pressures, N m (loaders.md f1 dl1/dtheta1)."""
        return self.lift_torque_and_arm(theta1, p1a, p1b)[0]

    def tilt_torque(self, theta2, p2a, p2b):
        """tau2 from the tilt pressures, N m (fh2 |dl2/dtheta2|, eq. 3.7)."""
        return self.tilt_torque_and_arm(theta2, p2a, p2b)[0]

    def lift_torque_and_arm(self, theta1, p1a, p1b):
        """(lift_torque, lift_lever_arm), the lever evaluated once (the online regression needs both)."""
        lever = self.lift.lever(theta1)
        return self.lift.extending_force(p1a, p1b) * lever, lever

    def tilt_torque_and_arm(self, theta2, p2a, p2b):
        """(tilt_torque, tilt_lever_arm), the lever evaluated once."""
        lever = self.tilt.lever(theta2)
        return self.tilt.extending_force(p2a, p2b) * lever, -lever

    # -- gravity (eq. 5.1-5.2) ---------------------------------------------------------------
    # Each takes phi = gravity_columns(...), computed once per sample set and shared.
    def gravity_columns(self, theta1, theta2, pitch=0.0, roll=0.0):
        """phi of eq. 5.2 (felfw.model), shape (5,) or (5, n)."""
        return self.model.dynamics.gravity_regressor(theta1, theta2, pitch, roll)

    def payload_regressor(self, phi):
        """dG1/dm, N m/kg."""
        return self._per_kg.of(phi)

    def payload_regressor_tool(self, phi):
        """dG2/dm, N m/kg: the payload's moment about the tool pivot M."""
        return self._per_kg_tool.of(phi)

    def tool_gravity(self, phi):
        """G1 of the empty implement (config mass properties), N m."""
        return self._tool.of(phi)

    def tool_gravity_tool(self, phi):
        """G2 of the empty implement, N m."""
        return self._tool_tool.of(phi)

    def gravity_weightings(self, phi: list) -> list[float]:
        """[tool_gravity, payload_regressor, tool_gravity_tool, payload_regressor_tool] of one
        sample's phi as a list of five floats (gravity_columns_one), in one call: the online regression's."""
        return _weigh(self._one_sample, phi)

    @staticmethod
    def boom_regressors(phi):
        """The columns of eq. 5.2 multiplying (M1 MX1, M1 MY1), shape (2,) or (n, 2)."""
        return phi[3:5].T

    # -- inertia and Coriolis (eq. 3.15) -------------------------------------------------------
    def dynamic_torques(self, theta2, theta1_dot, theta2_dot, theta1_ddot, theta2_ddot):
        """(D1, D2, dD1/dm, dD2/dm): A(theta) theta_ddot + C(theta, theta_dot) theta_dot of the
        empty implement (N m), and its change per kg of payload (N m/kg; exact: a point-mass
        payload enters A and C linearly)."""
        # the change per kg as the difference of 1 kg and none: a closed form of dD/dm would round
        # differently, and the online estimate is held bit for bit (tests/payload)
        d1, d2, e1, e2 = self.model.dynamics.inertia_coriolis_torques_pair(
            theta2, theta1_dot, theta2_dot, theta1_ddot, theta2_ddot, 0.0, 1.0)
        return d1, d2, e1 - d1, e2 - d2
