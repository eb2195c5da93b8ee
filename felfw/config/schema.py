"""The pydantic schema of a machine config.

Units are in every key's suffix, as in ../shared/reference/loaders.json. Range checks exist to
catch unit mistakes (a bore in mm where metres are expected, a pressure in Pa where bar is
expected), so each bound is wide enough for any real loader and narrow enough to reject the
wrong unit. Unknown keys are errors everywhere.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_validator

from felfw.bus.keys import chunk

_UNIT_WORDS = {
    "m": "metres",
    "deg": "degrees",
    "kg": "kilograms",
    "kgm2": "kg m^2",
    "m3": "cubic metres",
    "Pa": "pascals",
    "bar": "bar",
    "s": "seconds",
    "hz": "hertz",
    "rpm": "rpm",
    "cm3_per_rev": "cm^3 per revolution",
    "m3_per_s_sqrtPa": "m^3/(s sqrt(Pa))",
    "1": "a normalised value",
    "count": "a count",
}


def Ranged(lo: float, hi: float, unit: str, description: str = "", kind: type = float) -> Any:
    """A number that must lie in lo..hi; the error says the unit, so a unit slip is obvious."""
    word = _UNIT_WORDS.get(unit, unit)

    def check(v: float) -> float:
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError(f"expected a finite number of {word} ({lo:g}..{hi:g})")
        if not (lo <= v <= hi):
            raise ValueError(f"expected {word} ({lo:g}..{hi:g})")
        return v

    return Annotated[
        kind,
        AfterValidator(check),
        Field(description=f"{description} [{unit}]".strip(), json_schema_extra={"minimum": lo, "maximum": hi}),
    ]


def _pair_in(lo: float, hi: float, unit: str, description: str = "", min_span: float = 0.0) -> Any:
    """[low, high] within lo..hi; min_span catches a stroke written in radians where degrees are expected."""
    word = _UNIT_WORDS.get(unit, unit)

    def check(v: tuple[float, float]) -> tuple[float, float]:
        a, b = v
        if not (lo <= a < b <= hi):
            raise ValueError(f"expected [low, high] in {word}, low < high, within {lo:g}..{hi:g}")
        if b - a < min_span:
            raise ValueError(f"[{a:g}, {b:g}] spans {b - a:g} {word}; a joint's stroke spans at least {min_span:g}: "
                             f"radians instead of {word}?")
        return v

    return Annotated[tuple[float, float], AfterValidator(check), Field(description=f"{description} [{unit}]")]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# --- machine, scheduler, bus ---------------------------------------------------------------


class MachineSection(Strict):
    name: str = Field("demo", description="the {machine} chunk of every Zenoh key")

    @field_validator("name")
    @classmethod
    def _key_chunk(cls, v: str) -> str:
        try:
            return chunk(v, "machine name")
        except ValueError:
            raise ValueError("expected a lowercase key chunk (letters, digits, _ - .)") from None


class RealtimeSection(Strict):
    priority: Ranged(1, 99, "priority", "SCHED_FIFO priority", int) | None = None
    cpus: list[Annotated[int, Field(ge=0, le=1023)]] | None = None


class SchedulerSection(Strict):
    rate_hz: Ranged(1, 10000, "hz", "base tick rate") = 100.0
    stats_period_s: Ranged(0.05, 60, "s", "statistics publication period") = 1.0
    realtime: RealtimeSection = RealtimeSection()


class BusSection(Strict):
    enabled: bool = True
    mode: Literal["peer", "client"] = "peer"
    listen: list[str] = ["tcp/127.0.0.1:7447"]
    connect: list[str] = []
    scouting_multicast: bool = False
    config_file: str | None = Field(None, description="an external Zenoh JSON5 config; replaces mode/listen/connect")
    decimation: dict[str, Annotated[int, Field(ge=1, le=100000)]] = Field(
        default_factory=dict, description="per-signal publication divider"
    )

    @field_validator("listen", "connect")
    @classmethod
    def _endpoints(cls, v: list[str]) -> list[str]:
        for e in v:  # Zenoh's own error for a bad one names its Rust sources
            if not re.fullmatch(r"[a-z][a-z0-9+-]*/\S+", e):
                raise ValueError(f"{e!r} is not a Zenoh endpoint (expected <protocol>/<address>, e.g. tcp/127.0.0.1:7447)")
        return v


# --- loader, implement, hydraulics, sensors ----------------------------------------------------


class BoomSection(Strict):
    mass_kg: Ranged(10, 5000, "kg", "boom mass")
    MX1_m: Ranged(-5, 5, "m", "boom COG along F->M")
    MY1_m: Ranged(-2, 2, "m", "boom COG perpendicular to F->M")
    ZZ1_kgm2: Ranged(0, 1e5, "kgm2", "boom inertia about its COG")


class _Cylinder(Strict):
    count: Ranged(1, 4, "count", "cylinders in parallel", int)
    bore_m: Ranged(0.02, 0.3, "m", "piston diameter")
    rod_m: Ranged(0.01, 0.25, "m", "rod diameter")
    delta_deg: Ranged(-180, 180, "deg", "mounting angle offset")
    dead_volume_per_chamber_m3: Ranged(0, 0.01, "m3", "hose and port volume per chamber")

    @model_validator(mode="after")
    def _rod_fits(self):
        if self.rod_m >= self.bore_m:
            raise ValueError(f"rod_m = {self.rod_m}: must be smaller than bore_m = {self.bore_m}")
        return self


class LiftCylinderSection(_Cylinder):
    rA_m: Ranged(0.05, 5, "m", "mast anchor distance from F")
    rB_m: Ranged(0.05, 5, "m", "rod end distance from F along the boom")


class TiltCylinderSection(_Cylinder):
    rC_m: Ranged(0.05, 5, "m", "boom anchor distance from M")
    rD_m: Ranged(0.05, 5, "m", "tool carrier anchor distance from M")


class LoaderSection(Strict):
    model: str
    description: str = ""
    rated_payload_kg: Ranged(50, 10000, "kg", "rated payload")
    h0_m: Ranged(0.3, 6, "m", "boom pivot height above ground")
    FM_m: Ranged(0.3, 8, "m", "boom length F->M")
    boom_angle_range_deg: _pair_in(0, 180, "deg", "theta1 stroke limits", min_span=10)
    tool_angle_range_deg: _pair_in(-180, 180, "deg", "theta2 stroke limits", min_span=10)
    boom: BoomSection
    lift_cylinder: LiftCylinderSection
    tilt_cylinder: TiltCylinderSection


class ImplementSection(Strict):
    name: str
    description: str = ""
    ME_m: Ranged(0.1, 4, "m", "tool length M->E")
    mass_kg: Ranged(5, 5000, "kg", "implement mass")
    MX2_m: Ranged(-4, 4, "m", "tool COG along M->E")
    MY2_m: Ranged(-4, 4, "m", "tool COG perpendicular to M->E")
    ZZ2_kgm2: Ranged(0, 1e5, "kgm2", "tool inertia about its COG")
    max_payload_kg: Ranged(10, 10000, "kg", "largest payload the implement takes")
    payload_cog_m: tuple[float, float] = Field(description="payload COG in the tool frame [m]")


class OrificeCoefficients(Strict):
    supply_to_a: Ranged(1e-9, 1e-5, "m3_per_s_sqrtPa")
    b_to_tank: Ranged(1e-9, 1e-5, "m3_per_s_sqrtPa")
    supply_to_b: Ranged(1e-9, 1e-5, "m3_per_s_sqrtPa")
    a_to_tank: Ranged(1e-9, 1e-5, "m3_per_s_sqrtPa")


class HydraulicsSection(Strict):
    source: str = ""
    priority: str = ""
    orifice_coefficients_m3_per_s_sqrtPa: OrificeCoefficients
    bulk_modulus_Pa: Ranged(1e8, 1e10, "Pa", "oil bulk modulus")
    tank_pressure_bar: Ranged(0, 20, "bar")
    relief_pressure_bar: Ranged(20, 450, "bar")
    inlet_compensator_margin_bar: Ranged(1, 60, "bar")
    pump_displacement_cm3_per_rev: Ranged(1, 500, "cm3_per_rev")
    engine_rpm_range: _pair_in(100, 5000, "rpm")
    spool_time_constant_s: Ranged(0.001, 1, "s")
    dead_zone_normalised_current: _pair_in(-1, 1, "1")
    command_range_normalised_current: _pair_in(-1, 1, "1")


class AngleSensor(Strict):
    rate_hz: Ranged(1, 10000, "hz")
    resolution_deg: Ranged(0, 5, "deg")
    noise_std_deg: Ranged(0, 5, "deg")


class PressureSensor(Strict):
    rate_hz: Ranged(1, 10000, "hz")
    range_bar: _pair_in(0, 1000, "bar")
    accuracy_bar: Ranged(0, 50, "bar")
    noise_std_bar: Ranged(0, 50, "bar")


class ExtensionSensor(Strict):
    rate_hz: Ranged(1, 10000, "hz")
    resolution_m: Ranged(0, 0.05, "m")


class RateOnly(Strict):
    rate_hz: Ranged(0.1, 10000, "hz")


class SensorsSection(Strict):
    boom_angle: AngleSensor
    tool_angle: AngleSensor
    cylinder_pressures: PressureSensor
    supply_pressures: PressureSensor
    cylinder_extensions: ExtensionSensor
    tractor_imu: RateOnly
    joystick: RateOnly
    engine_rpm: RateOnly


# A pressure transducer's zero and gain within about 5 x its stated accuracy (loaders.json:
# cylinder transducers 4 bar of 400 bar, i.e. 1 %, supply transducers 1.5 bar): one further off
# is broken, not miscalibrated, and a value in Pa, psi or percent lands outside.
CYLINDER_OFFSET_BAR, CYLINDER_GAIN = 20.0, 0.05
SUPPLY_OFFSET_BAR, SUPPLY_GAIN = 7.5, 0.02
# A channel's alignment delay (felfw.drivers.calibration): CAN frames, a transducer's filter and
# a tick or two are a few tens of ms; a value in ms lands outside.
MAX_DELAY_S = 0.1


class CalibrationSection(Strict):
    """What the sensor drivers apply to each reading (felfw.drivers.calibration): corrected =
    gain x raw + offset, then held back by the channel's delay."""

    theta1_offset_deg: Ranged(-180, 180, "deg") = 0.0
    theta2_offset_deg: Ranged(-180, 180, "deg") = 0.0
    theta1_gain: Ranged(0.5, 2, "1") = 1.0  # theta = gain x raw + offset (the dealer's inclinometer, sim.dealer)
    theta2_gain: Ranged(0.5, 2, "1") = 1.0
    x1_gain: Ranged(0.1, 10, "1") = 1.0
    x1_offset_m: Ranged(-2, 2, "m") = 0.0
    x2_gain: Ranged(0.1, 10, "1") = 1.0
    x2_offset_m: Ranged(-2, 2, "m") = 0.0
    # each pressure transducer: p = gain x raw + offset (felfw identify's pressure_gain, pressure_offset)
    p1a_gain: Ranged(1 - CYLINDER_GAIN, 1 + CYLINDER_GAIN, "1") = 1.0
    p1a_offset_bar: Ranged(-CYLINDER_OFFSET_BAR, CYLINDER_OFFSET_BAR, "bar") = 0.0
    p1b_gain: Ranged(1 - CYLINDER_GAIN, 1 + CYLINDER_GAIN, "1") = 1.0
    p1b_offset_bar: Ranged(-CYLINDER_OFFSET_BAR, CYLINDER_OFFSET_BAR, "bar") = 0.0
    p2a_gain: Ranged(1 - CYLINDER_GAIN, 1 + CYLINDER_GAIN, "1") = 1.0
    p2a_offset_bar: Ranged(-CYLINDER_OFFSET_BAR, CYLINDER_OFFSET_BAR, "bar") = 0.0
    p2b_gain: Ranged(1 - CYLINDER_GAIN, 1 + CYLINDER_GAIN, "1") = 1.0
    p2b_offset_bar: Ranged(-CYLINDER_OFFSET_BAR, CYLINDER_OFFSET_BAR, "bar") = 0.0
    ps_gain: Ranged(1 - SUPPLY_GAIN, 1 + SUPPLY_GAIN, "1") = 1.0
    ps_offset_bar: Ranged(-SUPPLY_OFFSET_BAR, SUPPLY_OFFSET_BAR, "bar") = 0.0
    ppb_gain: Ranged(1 - SUPPLY_GAIN, 1 + SUPPLY_GAIN, "1") = 1.0
    ppb_offset_bar: Ranged(-SUPPLY_OFFSET_BAR, SUPPLY_OFFSET_BAR, "bar") = 0.0
    # how long the driver holds each channel back, to line it up with one that reports late
    # (a late sensor cannot be advanced: felfw.drivers.calibration, felfw identify's time_delay)
    theta1_delay_s: Ranged(0, MAX_DELAY_S, "s") = 0.0
    theta2_delay_s: Ranged(0, MAX_DELAY_S, "s") = 0.0
    x1_delay_s: Ranged(0, MAX_DELAY_S, "s") = 0.0
    x2_delay_s: Ranged(0, MAX_DELAY_S, "s") = 0.0
    p1a_delay_s: Ranged(0, MAX_DELAY_S, "s") = 0.0
    p1b_delay_s: Ranged(0, MAX_DELAY_S, "s") = 0.0
    p2a_delay_s: Ranged(0, MAX_DELAY_S, "s") = 0.0
    p2b_delay_s: Ranged(0, MAX_DELAY_S, "s") = 0.0
    ps_delay_s: Ranged(0, MAX_DELAY_S, "s") = 0.0
    ppb_delay_s: Ranged(0, MAX_DELAY_S, "s") = 0.0
    # each valve path's flow per the model's (felfw.control.valve_flow_calibration, sim.dealer)
    lift_a_to_tank_gain: Ranged(0.5, 2, "1") = 1.0
    lift_supply_to_b_gain: Ranged(0.5, 2, "1") = 1.0
    lift_supply_to_a_gain: Ranged(0.5, 2, "1") = 1.0
    tilt_supply_to_a_gain: Ranged(0.5, 2, "1") = 1.0
    tilt_supply_to_b_gain: Ranged(0.5, 2, "1") = 1.0
    # the tilt section's dead zone as measured (normalised current); None: the hydraulics section's
    tilt_dead_zone_low: Ranged(-0.9, 0, "1") | None = None
    tilt_dead_zone_high: Ranged(0, 0.9, "1") | None = None


class PluginSpec(Strict):
    type: str = Field(description="entry-point name in group felfw.plugins")
    rate_hz: Ranged(0.1, 10000, "hz") | None = Field(None, description="must divide scheduler.rate_hz; default: base rate")
    fallback: str | None = Field(None, description="plugin activated when this one fails")
    enabled: bool = Field(True, description="false: configured but idle (e.g. a fallback)")
    params: dict[str, Any] = Field(default_factory=dict)

    @field_validator("type")
    @classmethod
    def _nonempty(cls, v: str) -> str:
        if not v.strip():
            raise ValueError("expected a plugin type name")
        return v


class MachineConfig(Strict):
    machine: MachineSection = MachineSection()
    scheduler: SchedulerSection = SchedulerSection()
    bus: BusSection = BusSection()
    loader: LoaderSection
    implement: ImplementSection
    hydraulics: HydraulicsSection
    sensors: SensorsSection
    calibration: CalibrationSection = CalibrationSection()
    plugins: dict[str, PluginSpec] = Field(default_factory=dict)

    # which file set each key path, for error messages (felfw.config.loader)
    _provenance: dict = PrivateAttr(default_factory=dict)

    @field_validator("plugins")
    @classmethod
    def _plugin_names(cls, v: dict[str, PluginSpec]) -> dict[str, PluginSpec]:
        for name in v:
            try:
                chunk(name, "plugin name")
            except ValueError:
                raise ValueError(f"plugin name {name!r}: use lowercase letters, digits, _ - .") from None
        return v

    def section_dict(self, section: str) -> dict[str, Any]:
        """A section as a plain dict with the YAML key names (units in the suffixes)."""
        return getattr(self, section).model_dump(mode="python")

    @property
    def full_scale_kg(self) -> float:
        """loaders.md: FS = min(loader rated_payload_kg, implement max_payload_kg)."""
        return float(min(self.loader.rated_payload_kg, self.implement.max_payload_kg))
