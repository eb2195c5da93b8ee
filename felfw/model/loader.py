"""LoaderModel: one loader with one implement, built from the config sections."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Mapping

from felfw.model.dynamics import LoaderDynamics
from felfw.model.geometry import CylinderGeometry, LoaderGeometry
from felfw.model.kinematics import LoaderKinematics
from felfw.model.params import ImplementParams, LoaderParams, implement_params, loader_params

if TYPE_CHECKING:  # pragma: no cover
    from felfw.config.schema import MachineConfig


SHARED_MODELS = 8  # parameter sets kept (a fleet campaign samples many machines, one at a time)
_SHARED: dict[tuple, "LoaderModel"] = {}


class LoaderModel:
    """The pure loader model shared by the simulator, ESL, payload estimation and calibration.

    Attributes (all SI: m, rad, kg, Pa, m^2, m^3):
      loader, implement   the parameters (LoaderParams, ImplementParams)
      lift, tilt          CylinderGeometry: length/lever/position/angle_from_position/chamber_volumes,
                          area_a, area_b, stroke (h1 and h2 of loaders.md)
      geometry            LoaderGeometry: joint_torques(), required_flow_ratio() (eq. 4.4)
      dynamics            LoaderDynamics: mass_matrix(), coriolis_*(), gravity(), gravity_regressor() (3.15, 5.2)
      kinematics          LoaderKinematics: tool_height() (3.13), gamma() (3.14)
      full_scale_kg       min(rated_payload_kg, max_payload_kg) (loaders.md "Payload")
    """

    def __init__(self, loader: LoaderParams, implement: ImplementParams) -> None:
        self.loader = loader
        self.implement = implement
        self.lift = CylinderGeometry(loader.lift, loader.boom_range_rad, +1, a_is_piston=True, name="loader.lift_cylinder")
        self.tilt = CylinderGeometry(loader.tilt, loader.tool_range_rad, -1, a_is_piston=False, name="loader.tilt_cylinder")
        self.geometry = LoaderGeometry(self.lift, self.tilt)
        self.dynamics = LoaderDynamics(loader.FM_m, loader.boom, implement)
        self.kinematics = LoaderKinematics(loader.h0_m, loader.FM_m, implement.ME_m)
        self.full_scale_kg = min(loader.rated_payload_kg, implement.max_payload_kg)

    @classmethod
    def from_sections(cls, loader: Mapping[str, Any], implement: Mapping[str, Any]) -> "LoaderModel":
        """From plain dicts with the YAML key names (angles in degrees in `_deg` keys).

        One instance per parameter set in a process (the last SHARED_MODELS sets): the model is
        not changed after construction, so the firmware's plugins (ESL, the flow limiter, the
        watchdog, payload) share one, and with it the cylinders' lever memo and the memory a
        tick touches (issue 17: the wall-clock tick runs cold)."""
        lp, ip = loader_params(loader), implement_params(implement)
        key = (cls, repr(lp), repr(ip))  # repr: every field, -0.0 and NaN told apart
        model = _SHARED.pop(key, None) or cls(lp, ip)
        _SHARED[key] = model  # the newest last
        if len(_SHARED) > SHARED_MODELS:
            del _SHARED[next(iter(_SHARED))]
        return model

    @classmethod
    def from_config(cls, cfg: "MachineConfig") -> "LoaderModel":
        """From a validated MachineConfig (felfw.config.load_config)."""
        return cls.from_sections(cfg.section_dict("loader"), cfg.section_dict("implement"))

    @property
    def boom_range(self) -> tuple[float, float]:
        """theta1 end stops, rad."""
        return self.loader.boom_range_rad

    @property
    def tool_range(self) -> tuple[float, float]:
        """theta2 end stops, rad."""
        return self.loader.tool_range_rad

    def static_pressure_torques(self, theta1, theta2, payload_kg: float = 0.0, pitch=0.0, roll=0.0):
        """Gravity torques (G1, G2), N m, that the cylinders hold at rest (shorthand for dynamics.gravity)."""
        return self.dynamics.gravity(theta1, theta2, payload_kg, pitch, roll)

    def __repr__(self) -> str:
        return f"LoaderModel({self.loader.model} + {self.implement.name})"
