"""The pure loader model (no I/O): geometry h1/h2, dynamics eq. 3.13-3.15, gravity regressor 5.2.

    from felfw.model import LoaderModel
    model = LoaderModel.from_config(cfg)            # or LoaderModel.from_sections(loader_dict, implement_dict)
    x1 = model.lift.position(theta1)                # m, 0 = retracted
    G1, G2 = model.dynamics.gravity(theta1, theta2, payload_kg=600.0, pitch=0.02)
    r_ref = model.geometry.required_flow_ratio(theta1, theta2)   # eq. 4.4

Functions take floats or numpy arrays. SI everywhere; angles in rad.
"""

from felfw.model.dynamics import GRAVITY_M_PER_S2, LinkMass, LoaderDynamics, gravity_components, point_mass_gravity_torque
from felfw.model.geometry import CylinderGeometry, LoaderGeometry
from felfw.model.kinematics import LoaderKinematics
from felfw.model.loader import LoaderModel
from felfw.model.params import BoomParams, CylinderParams, ImplementParams, LoaderParams, implement_params, loader_params

__all__ = [
    "GRAVITY_M_PER_S2",
    "BoomParams",
    "CylinderGeometry",
    "CylinderParams",
    "ImplementParams",
    "LinkMass",
    "LoaderDynamics",
    "LoaderGeometry",
    "LoaderKinematics",
    "LoaderModel",
    "LoaderParams",
    "gravity_components",
    "implement_params",
    "loader_params",
    "point_mass_gravity_torque",
]
