"""What payload estimation needs from the loader model (felfw.model), arranged as regressors:
joint torques from the cylinder pressures and the gravity columns of eq. 5.1-5.2, in the world
frame of a tilted tractor (pitch > 0 nose up, roll: felfw.model.dynamics).

Numpy-vectorised: arrays for offline runs, floats online. Angles in rad, pressures in Pa,
torques in N m, masses in kg, lengths in m.
"""

from __future__ import annotations

import numpy as np

from felfw.model import LoaderModel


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
        self._per_kg = np.array([1.0, cx, cy, 0.0, 0.0])
        self._tool = np.array([imp.mass_kg, imp.mass_kg * imp.MX2_m, imp.mass_kg * imp.MY2_m, 0.0, 0.0])
        # the same for G2 (the tool's moment about M): no FM term
        self._per_kg_tool = np.array([0.0, cx, cy, 0.0, 0.0])
        self._tool_tool = np.array([0.0, imp.mass_kg * imp.MX2_m, imp.mass_kg * imp.MY2_m, 0.0, 0.0])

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
        return self.lift.extending_force(p1a, p1b) * self.lift.lever(theta1)

    def tilt_torque(self, theta2, p2a, p2b):
        """tau2 from the tilt pressures, N m (fh2 |dl2/dtheta2|, eq. 3.7)."""
        return self.tilt.extending_force(p2a, p2b) * self.tilt.lever(theta2)

    # -- gravity (eq. 5.1-5.2) ---------------------------------------------------------------
    # Each takes phi = gravity_columns(...), computed once per sample set and shared.
    def gravity_columns(self, theta1, theta2, pitch=0.0, roll=0.0):
        """phi of eq. 5.2 (felfw.model), shape (5,) or (5, n)."""
        return self.model.dynamics.gravity_regressor(theta1, theta2, pitch, roll)

    def payload_regressor(self, phi):
        """dG1/dm, N m/kg."""
        return self._per_kg @ phi

    def payload_regressor_tool(self, phi):
        """dG2/dm, N m/kg: the payload's moment about the tool pivot M."""
        return self._per_kg_tool @ phi

    def tool_gravity(self, phi):
        """G1 of the empty implement (config mass properties), N m."""
        return self._tool @ phi

    def tool_gravity_tool(self, phi):
        """G2 of the empty implement, N m."""
        return self._tool_tool @ phi

    @staticmethod
    def boom_regressors(phi):
        """The columns of eq. 5.2 multiplying (M1 MX1, M1 MY1), shape (2,) or (n, 2)."""
        return phi[3:5].T

    # -- inertia and Coriolis (eq. 3.15) -------------------------------------------------------
    def dynamic_torques(self, theta2, theta1_dot, theta2_dot, theta1_ddot, theta2_ddot):
        """(D1, D2, dD1/dm, dD2/dm): A(theta) theta_ddot + C(theta, theta_dot) theta_dot of the
        empty implement (N m), and its change per kg of payload (N m/kg; exact: a point-mass
        payload enters A and C linearly)."""
        dyn = self.model.dynamics

        def torques(m):
            a11, a12, a22 = dyn.mass_matrix(theta2, m)
            c1, c2 = dyn.coriolis_torques(theta2, theta1_dot, theta2_dot, m)
            return a11 * theta1_ddot + a12 * theta2_ddot + c1, a12 * theta1_ddot + a22 * theta2_ddot + c2

        d1, d2 = torques(0.0)
        e1, e2 = torques(1.0)
        return d1, d2, e1 - d1, e2 - d2
