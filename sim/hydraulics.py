"""The tractor-side hydraulics parameters (the config's `hydraulics` section) in SI units."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from felfw.errors import ConfigError

BAR = 1e5  # Pa


@dataclass(frozen=True)
class HydraulicsParams:
    """Orifice coefficients of Table 4.1 (m^3/s/sqrt(Pa), the same for both sections), bulk modulus (Pa),
    tank / relief / compensator-margin pressures (Pa), pump displacement (m^3/rev), spool lag (s),
    dead zone of Fig. 3.1 (normalised current) and the command range."""

    c_supply_a: float
    c_b_tank: float
    c_supply_b: float
    c_a_tank: float
    bulk_modulus: float
    p_tank: float
    p_relief: float
    compensator_margin: float
    displacement_m3_per_rev: float
    rpm_range: tuple[float, float]
    spool_time_constant: float
    dead_zone: tuple[float, float]
    command_range: tuple[float, float]

    @classmethod
    def from_section(cls, h: Mapping[str, Any], source: str = "hydraulics") -> "HydraulicsParams":
        try:
            c = h["orifice_coefficients_m3_per_s_sqrtPa"]
            out = cls(
                c_supply_a=float(c["supply_to_a"]),
                c_b_tank=float(c["b_to_tank"]),
                c_supply_b=float(c["supply_to_b"]),
                c_a_tank=float(c["a_to_tank"]),
                bulk_modulus=float(h["bulk_modulus_Pa"]),
                p_tank=float(h["tank_pressure_bar"]) * BAR,
                p_relief=float(h["relief_pressure_bar"]) * BAR,
                compensator_margin=float(h["inlet_compensator_margin_bar"]) * BAR,
                displacement_m3_per_rev=float(h["pump_displacement_cm3_per_rev"]) * 1e-6,
                rpm_range=(float(h["engine_rpm_range"][0]), float(h["engine_rpm_range"][1])),
                spool_time_constant=float(h["spool_time_constant_s"]),
                dead_zone=(float(h["dead_zone_normalised_current"][0]), float(h["dead_zone_normalised_current"][1])),
                command_range=(float(h["command_range_normalised_current"][0]), float(h["command_range_normalised_current"][1])),
            )
        except KeyError as e:
            raise ConfigError(f"{source}.{e.args[0]}: missing") from None
        except (TypeError, ValueError, IndexError) as e:
            raise ConfigError(f"{source}: {e}") from None
        lo, hi = out.dead_zone
        if not out.command_range[0] < lo <= 0.0 <= hi < out.command_range[1]:
            raise ConfigError(
                f"{source}.dead_zone_normalised_current = [{lo:g}, {hi:g}]: expected lo <= 0 <= hi inside the command range"
            )
        if not out.p_tank < out.p_tank + out.compensator_margin < out.p_relief:
            raise ConfigError(f"{source}: expected tank + compensator margin < relief pressure")
        if out.spool_time_constant <= 0.0:
            raise ConfigError(f"{source}.spool_time_constant_s = {out.spool_time_constant:g}: expected > 0")
        return out

    def pump_flow(self, rpm: float) -> float:
        """Fixed-displacement pump, m^3/s: displacement x engine speed."""
        return self.displacement_m3_per_rev * rpm / 60.0
