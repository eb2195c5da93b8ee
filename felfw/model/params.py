"""Loader and implement parameters, read from the YAML sections (key names of loaders.json).

The YAML carries angles in degrees (`_deg` keys); everything here is SI (m, kg, kg m^2, rad).
Bad or missing keys raise ConfigError naming the key path and what was expected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from felfw.errors import ConfigError


@dataclass(frozen=True)
class CylinderParams:
    """A group of `count` identical cylinders in parallel between two links.

    r_near_m, r_far_m: anchor distances from the joint (lift: rA, rB from F; tilt: rC, rD from M).
    delta_rad: the fixed angle offset of loaders.md (lift: phi = theta1 + delta; tilt: phi = delta - theta2).
    """

    count: int
    bore_m: float
    rod_m: float
    r_near_m: float
    r_far_m: float
    delta_rad: float
    dead_volume_per_chamber_m3: float


@dataclass(frozen=True)
class BoomParams:
    mass_kg: float
    MX1_m: float  # COG along F->M
    MY1_m: float  # COG perpendicular to F->M (rotated +90 deg)
    ZZ1_kgm2: float  # inertia about the boom's own COG


@dataclass(frozen=True)
class ImplementParams:
    name: str
    ME_m: float
    mass_kg: float
    MX2_m: float  # COG along M->E
    MY2_m: float  # COG perpendicular to M->E
    ZZ2_kgm2: float  # inertia about the implement's own COG
    max_payload_kg: float
    payload_cog_m: tuple[float, float]  # payload point mass in the tool frame (along, across)


@dataclass(frozen=True)
class LoaderParams:
    model: str
    rated_payload_kg: float
    h0_m: float
    FM_m: float
    boom_range_rad: tuple[float, float]
    tool_range_rad: tuple[float, float]
    boom: BoomParams
    lift: CylinderParams
    tilt: CylinderParams


class _Section:
    """Reads typed values from one plain-dict config section, naming the key path on error."""

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, Mapping):
            raise ConfigError(f"{path}: expected a mapping, got {type(data).__name__}")
        self.data = data
        self.path = path

    def sub(self, key: str) -> "_Section":
        return _Section(self._raw(key), f"{self.path}.{key}")

    def _raw(self, key: str) -> Any:
        if key not in self.data:
            raise ConfigError(f"{self.path}.{key}: missing")
        return self.data[key]

    def number(self, key: str, lo: float | None = None, hi: float | None = None, what: str = "") -> float:
        value = self._raw(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{self.path}.{key} = {value!r}: expected a finite number")
        value = float(value)
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise ConfigError(f"{self.path}.{key} = {value:g}: expected {what or 'a value'} in {lo:g}..{hi:g}")
        return value

    def pair(self, key: str, lo: float, hi: float, what: str, increasing: bool = True) -> tuple[float, float]:
        value = self._raw(key)
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise ConfigError(f"{self.path}.{key} = {value!r}: expected a pair [a, b]")
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ConfigError(f"{self.path}.{key} = {list(value)!r}: expected {what} in {lo:g}..{hi:g}")
            out.append(float(v))
        if increasing and not out[0] < out[1]:
            raise ConfigError(f"{self.path}.{key} = {list(value)!r}: expected [min, max] with min < max")
        return out[0], out[1]

    def text(self, key: str, default: str = "") -> str:
        value = self.data.get(key, default)
        return str(value)


def _cylinder(sec: _Section, near: str, far: str) -> CylinderParams:
    count = sec.number("count", 1, 4, "a cylinder count")
    if count != int(count):
        raise ConfigError(f"{sec.path}.count = {count:g}: expected a whole number")
    bore = sec.number("bore_m", 0.02, 0.3, "metres")
    rod = sec.number("rod_m", 0.01, 0.25, "metres")
    if rod >= bore:
        raise ConfigError(f"{sec.path}.rod_m = {rod:g}: must be smaller than bore_m = {bore:g}")
    return CylinderParams(
        count=int(count),
        bore_m=bore,
        rod_m=rod,
        r_near_m=sec.number(near, 0.05, 5.0, "metres"),
        r_far_m=sec.number(far, 0.05, 5.0, "metres"),
        delta_rad=math.radians(sec.number("delta_deg", -180.0, 180.0, "degrees")),
        dead_volume_per_chamber_m3=sec.number("dead_volume_per_chamber_m3", 0.0, 0.05, "cubic metres"),
    )


def loader_params(loader: Mapping[str, Any], source: str = "loader") -> LoaderParams:
    """LoaderParams from the `loader` section (plain dict with the YAML key names)."""
    sec = _Section(loader, source)
    boom = sec.sub("boom")
    b_lo, b_hi = sec.pair("boom_angle_range_deg", 0.0, 180.0, "degrees")
    t_lo, t_hi = sec.pair("tool_angle_range_deg", -180.0, 180.0, "degrees")
    return LoaderParams(
        model=sec.text("model", "?"),
        rated_payload_kg=sec.number("rated_payload_kg", 0.0, 20000.0, "kilograms"),
        h0_m=sec.number("h0_m", 0.0, 10.0, "metres"),
        FM_m=sec.number("FM_m", 0.2, 10.0, "metres"),
        boom_range_rad=(math.radians(b_lo), math.radians(b_hi)),
        tool_range_rad=(math.radians(t_lo), math.radians(t_hi)),
        boom=BoomParams(
            mass_kg=boom.number("mass_kg", 1.0, 20000.0, "kilograms"),
            MX1_m=boom.number("MX1_m", -10.0, 10.0, "metres"),
            MY1_m=boom.number("MY1_m", -10.0, 10.0, "metres"),
            ZZ1_kgm2=boom.number("ZZ1_kgm2", 0.0, 1e5, "kg m^2"),
        ),
        lift=_cylinder(sec.sub("lift_cylinder"), "rA_m", "rB_m"),
        tilt=_cylinder(sec.sub("tilt_cylinder"), "rC_m", "rD_m"),
    )


def implement_params(implement: Mapping[str, Any], source: str = "implement") -> ImplementParams:
    """ImplementParams from the `implement` section (plain dict with the YAML key names)."""
    sec = _Section(implement, source)
    cog = sec.pair("payload_cog_m", -5.0, 5.0, "metres", increasing=False)
    return ImplementParams(
        name=sec.text("name", "?"),
        ME_m=sec.number("ME_m", 0.05, 5.0, "metres"),
        mass_kg=sec.number("mass_kg", 1.0, 10000.0, "kilograms"),
        MX2_m=sec.number("MX2_m", -5.0, 5.0, "metres"),
        MY2_m=sec.number("MY2_m", -5.0, 5.0, "metres"),
        ZZ2_kgm2=sec.number("ZZ2_kgm2", 0.0, 1e5, "kg m^2"),
        max_payload_kg=sec.number("max_payload_kg", 0.0, 20000.0, "kilograms"),
        payload_cog_m=cog,
    )
