"""What payload estimation needs from the loader model: joint torques from the cylinder
pressures and the gravity regressors of eq. 5.1-5.2, in the world frame of a tilted tractor.

The cylinder geometry (lever arms, areas) belongs to felfw.model; this module only arranges
it into regressors. Everything is numpy-vectorised: arrays for offline runs, floats online.

Angles in rad, pressures in Pa, torques in N m, masses in kg, lengths in m.
Slope: ``pitch`` is the tractor's nose-up pitch and rotates the loader plane in the world, so
the boom's world angle from the downward vertical is theta1 + pitch; ``roll`` tilts the loader
plane out of the vertical, leaving g cos(roll) in it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

G = 9.81  # m/s^2, as in the simulator and the thesis


@dataclass(frozen=True)
class CylinderGeometry:
    """One cylinder group: count in parallel, chamber areas (m^2) and the triangle of loaders.md."""

    count: int
    area_piston_m2: float
    area_rod_side_m2: float
    r_base_m: float  # rA (lift) or rC (tilt)
    r_end_m: float  # rB (lift) or rD (tilt)
    delta_rad: float


def _cylinder(sec: dict, r_base: str, r_end: str) -> CylinderGeometry:
    a_piston = math.pi * sec["bore_m"] ** 2 / 4.0
    a_rod = a_piston - math.pi * sec["rod_m"] ** 2 / 4.0
    return CylinderGeometry(int(sec["count"]), a_piston, a_rod, sec[r_base], sec[r_end], math.radians(sec["delta_deg"]))


@dataclass(frozen=True)
class LoaderTerms:
    """Geometry and mass properties of one loader + implement (loaders.md)."""

    FM_m: float
    boom_mass_kg: float
    boom_MX1_m: float
    boom_MY1_m: float
    tool_mass_kg: float
    tool_MX2_m: float
    tool_MY2_m: float
    payload_cog_m: tuple[float, float]
    full_scale_kg: float
    lift: CylinderGeometry
    tilt: CylinderGeometry

    @classmethod
    def from_config(cls, cfg) -> "LoaderTerms":
        ld, im = cfg.section_dict("loader"), cfg.section_dict("implement")
        return cls(
            FM_m=ld["FM_m"],
            boom_mass_kg=ld["boom"]["mass_kg"],
            boom_MX1_m=ld["boom"]["MX1_m"],
            boom_MY1_m=ld["boom"]["MY1_m"],
            tool_mass_kg=im["mass_kg"],
            tool_MX2_m=im["MX2_m"],
            tool_MY2_m=im["MY2_m"],
            payload_cog_m=tuple(im["payload_cog_m"]),
            full_scale_kg=float(cfg.full_scale_kg),
            lift=_cylinder(ld["lift_cylinder"], "rA_m", "rB_m"),
            tilt=_cylinder(ld["tilt_cylinder"], "rC_m", "rD_m"),
        )

    # -- cylinders (loaders.md "the geometric transformations h1, h2") ---------------------
    def lift_lever_arm(self, theta1):
        """dl1/dtheta1 (m/rad, > 0): lift cylinder force -> boom torque."""
        c = self.lift
        phi = theta1 + c.delta_rad
        l1 = np.sqrt(c.r_base_m**2 + c.r_end_m**2 - 2 * c.r_base_m * c.r_end_m * np.cos(phi))
        return c.r_base_m * c.r_end_m * np.sin(phi) / l1

    def tilt_lever_arm(self, theta2):
        """|dl2/dtheta2| (m/rad): tilt cylinder force -> tool torque."""
        c = self.tilt
        phi = c.delta_rad - theta2
        l2 = np.sqrt(c.r_base_m**2 + c.r_end_m**2 - 2 * c.r_base_m * c.r_end_m * np.cos(phi))
        return c.r_base_m * c.r_end_m * np.sin(phi) / l2

    def lift_force(self, p1a, p1b):
        """f1 = count (p1a A1a - p1b A1b), N (piston side a)."""
        c = self.lift
        return c.count * (p1a * c.area_piston_m2 - p1b * c.area_rod_side_m2)

    def tilt_force(self, p2a, p2b):
        """fh2 = count (p2a A2a - p2b A2b), N (eq. 3.7; rod side a, piston side b)."""
        c = self.tilt
        return c.count * (p2a * c.area_rod_side_m2 - p2b * c.area_piston_m2)

    def lift_torque(self, theta1, p1a, p1b):
        """tau1 from the lift pressures, N m."""
        return self.lift_force(p1a, p1b) * self.lift_lever_arm(theta1)

    def tilt_torque(self, theta2, p2a, p2b):
        """tau2 from the tilt pressures, N m."""
        return self.tilt_force(p2a, p2b) * self.tilt_lever_arm(theta2)

    # -- gravity (eq. 5.1-5.2) -------------------------------------------------------------
    @staticmethod
    def world_angles(theta1, theta2, pitch=0.0, roll=0.0):
        """(theta1 + pitch, theta1 + theta2 + pitch, g cos roll): the angles gravity sees."""
        t1w = theta1 + pitch
        return t1w, t1w + theta2, G * np.cos(roll)

    def payload_regressor(self, theta1, theta2, pitch=0.0, roll=0.0):
        """dG1/dm (N m/kg): a payload at payload_cog_m in the tool frame (eq. 5.1 with M2 += m)."""
        t1w, t12w, g = self.world_angles(theta1, theta2, pitch, roll)
        cx, cy = self.payload_cog_m
        return g * (self.FM_m * np.sin(t1w) + cx * np.sin(t12w) + cy * np.cos(t12w))

    def payload_regressor_tool(self, theta1, theta2, pitch=0.0, roll=0.0):
        """dG2/dm (N m/kg): the payload's moment about the tool pivot M."""
        _, t12w, g = self.world_angles(theta1, theta2, pitch, roll)
        cx, cy = self.payload_cog_m
        return g * (cx * np.sin(t12w) + cy * np.cos(t12w))

    def tool_gravity(self, theta1, theta2, pitch=0.0, roll=0.0):
        """G1 of the empty tool (implement only, from the config), N m: the M2 terms of eq. 5.1."""
        t1w, t12w, g = self.world_angles(theta1, theta2, pitch, roll)
        m = self.tool_mass_kg
        return g * m * (self.FM_m * np.sin(t1w) + self.tool_MX2_m * np.sin(t12w) + self.tool_MY2_m * np.cos(t12w))

    def tool_gravity_tool(self, theta1, theta2, pitch=0.0, roll=0.0):
        """G2 of the empty tool, N m."""
        _, t12w, g = self.world_angles(theta1, theta2, pitch, roll)
        m = self.tool_mass_kg
        return g * m * (self.tool_MX2_m * np.sin(t12w) + self.tool_MY2_m * np.cos(t12w))

    def boom_regressors(self, theta1, pitch=0.0, roll=0.0):
        """Columns of eq. 5.2 multiplying (M1 MX1, M1 MY1): g sin theta1, g cos theta1 (N m/(kg m))."""
        t1w, _, g = self.world_angles(theta1, 0.0, pitch, roll)
        return np.stack(np.broadcast_arrays(g * np.sin(t1w), g * np.cos(t1w)), axis=-1)

    def boom_gravity_cad(self, theta1, pitch=0.0, roll=0.0):
        """The boom's G1 from the config (CAD) COG, N m."""
        m1 = self.boom_mass_kg
        return self.boom_regressors(theta1, pitch, roll) @ np.array([m1 * self.boom_MX1_m, m1 * self.boom_MY1_m])
