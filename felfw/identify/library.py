"""The fixed library of candidate effects: one group per physical effect, fixed before any data
are seen, each carrying one family of the vocabulary below, the physical range of its
parameters (bounds) and the signal its effect shows against.

Two kinds:

- A *column* effect adds torque that is linear in its parameters beta: y = X theta + m r +
  (Z + m W) beta, with Z payload-free and W the payload-proportional part (N m per unit of
  beta and N m/kg per unit of beta). Friction, offsets, gains, masses are of this kind.
- A *correction* is an error in a measured signal (an angle sensor's zero or gain, the ground's
  inclination, a channel's delay): its parameters say how to correct the signals, and the
  declared model is evaluated on the corrected signals. Its columns are the sensitivity of the
  model's residual to the parameters at the current fit (felfw.identify.design), so it ranks
  with the column effects, and the refit applies it exactly.

The physics of every family is felfw.estimation.identified's (the firmware evaluates the same
functions); here each gets what identification needs besides. tau = torque at the boom joint,
l' = dl1/dtheta1 the lift lever arm, v = dtheta1/dt, F_a = n p1a A1a and F_b = n p1b A1b:

  coulomb_friction      sign(v) l'                       a constant seal force against the motion
  viscous_friction      l'^2 v                           force proportional to the rod speed
  pressure_friction     sign(v) l' F_a, sign(v) l' F_b   seal force growing with each chamber's pressure (Paper D)
  inertia               eq. 3.15 A theta'' + C theta'    accelerating the boom, tool and payload
  boom_cog_vs_extension x1 g s1, x1 g c1                 a boom mass whose COG moves with the stroke x1 (ch. 5: MX1(x1), MY1(x1))
  payload_cog           m g s12, m g c12                 the payload sits dx, dy from the configured payload_cog_m (ch. 5)
  pressure_offset       l'                               a constant pressure-transducer zero error (a force bias)
  pressure_gain         l' F_a, -l' F_b                  a pressure-transducer gain error on each chamber
  temperature           sign(v) l' dT, l'^2 v (r - 1), l'^2 v dT r   friction following the oil's viscosity r(T)
  angle_offset          d1, d2                           zero errors of the boom and tool angle sensors (correction)
  angle_gain            g1, g2                           gain errors of the angle sensors: theta read (1 + g) theta (correction)
  ground_inclination    alpha                            the tractor stands on an unmeasured slope (correction of pitch)
  time_delay            tau_s                            the pressure channels lag the angle channels (correction)
  none                  a smooth random signal           the placebo: what fitting noise alone gives; never a physical effect
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.signal import lfilter

from felfw.estimation.friction import oil_viscosity_ratio
from felfw.estimation.identified import PHYSICS, Effect
from felfw.estimation.quasi_static import MotionSamples
from felfw.identify.declared import window_means

if TYPE_CHECKING:  # pragma: no cover
    from felfw.identify.declared import DeclaredModel, RunPart

FAMILIES = (
    "coulomb_friction", "viscous_friction", "pressure_friction", "inertia", "boom_cog_vs_extension", "payload_cog",
    "pressure_offset", "pressure_gain", "angle_offset", "angle_gain", "time_delay", "ground_inclination", "temperature", "none",
)
# The placebo's correlation time: as slow as the slowest real effect within a run (s).
PLACEBO_TIME_CONSTANT_S = 1.0
DEG = math.pi / 180.0


@dataclass(frozen=True)
class Limits:
    """What bounds the parameters: the machine's transducers and hydraulics (the config's
    sensors and hydraulics sections; loaders.json's reference values by default)."""

    pressure_accuracy_Pa: float = 4.0e5
    pressure_range_Pa: float = 400e5
    relief_Pa: float = 190e5

    @classmethod
    def from_config(cls, cfg) -> "Limits":
        p = cfg.sensors.cylinder_pressures
        return cls(p.accuracy_bar * 1e5, (p.range_bar[1] - p.range_bar[0]) * 1e5, cfg.hydraulics.relief_pressure_bar * 1e5)


# "a few times its stated accuracy": a transducer further off than this is broken, not miscalibrated
SENSOR_ACCURACY_FACTOR = 4.0
# seal and guide friction of a sound cylinder stays below this share of its force at the relief pressure
FRICTION_FORCE_SHARE = 0.05
FRICTION_REFERENCE_SPEED_M_S = 0.05  # rod speed at which the viscous force is held to that share
ANGLE_ZERO_RAD = 3.0 * DEG  # an angle sensor's zero set at installation (i14's fleet: +-0.5 deg)
ANGLE_GAIN = 0.03  # an angle sensor's gain (i14's fleet: +-1 %)
SLOPE_RAD = 10.0 * DEG  # 18 %: steeper than this a loaded front loader is not worked
DELAY_S = 0.08  # a CAN frame, a transducer's filter and a firmware tick: a few tens of ms between channels
BOOM_MASS_SHARE = 0.6  # kg m per m of stroke per kg of boom: hoses and oil (30 % of the boom) moving up to 2 m per m
PAYLOAD_COG_SHARE = 0.5  # of the implement's length M->E, either way: the payload is in the implement
SIGMA_TOLERANCE = 1.0  # a parameter is out of its bound only by more than its standard deviation


@dataclass(frozen=True)
class Bound:
    """The physical range [lo, hi] of one parameter, and where it comes from."""

    parameter: str
    lo: float
    hi: float
    why: str

    def excess(self, value: float) -> float:
        """How far value lies outside [lo, hi] (0 inside), in the parameter's unit."""
        return max(self.lo - value, value - self.hi, 0.0)

    def check(self, value: float, std: float) -> dict | None:
        """The violation as the JSON reports it, or None when value is within the bound (or
        less than SIGMA_TOLERANCE standard deviations outside it)."""
        ex = self.excess(value)
        if ex <= 0.0 or ex <= SIGMA_TOLERANCE * std:
            return None
        return {"parameter": self.parameter, "value": float(f"{value:.6g}"), "std": float(f"{std:.3g}"),
                "bound": [float(f"{self.lo:.6g}"), float(f"{self.hi:.6g}")], "by": float(f"{ex:.4g}"),
                "by_std": None if std <= 0 else round(ex / std, 1), "why": self.why}


@dataclass(frozen=True)
class Signal:
    """What an effect shows against: a name, the display unit and a factor from SI."""

    name: str
    unit: str
    factor: float = 1.0

    def values(self, s: MotionSamples, part: RunPart, terms) -> np.ndarray:
        """At the run's windows (s: its window samples), in the display unit."""
        if self.name == "x1":
            return terms.lift.position(s.theta1) * self.factor
        if self.name == "t":
            return part.window_t * self.factor
        if self.name == "payload_kg":
            return np.full(len(s), np.nan if part.payload_kg is None else part.payload_kg) * self.factor
        return np.asarray(getattr(s, self.name), dtype=float) * self.factor


SPEED = Signal("theta1_dot", "deg/s", 1 / DEG)
ANGLE = Signal("theta1", "deg", 1 / DEG)
PRESSURE = Signal("p1a", "bar", 1e-5)


class Candidate:
    name: str = ""
    family: str = ""
    signal: Signal = ANGLE
    physics = ""

    @property
    def params(self) -> tuple[str, ...]:
        return PHYSICS[self.family].params

    @property
    def units(self) -> tuple[str, ...]:
        return PHYSICS[self.family].units

    @property
    def kind(self) -> str:
        return PHYSICS[self.family].kind

    @property
    def key(self) -> str:
        """Unique in a model (a family appears once; discovered terms each have their own)."""
        return self.family

    @property
    def effect(self) -> Effect:
        """The part of the identified model (felfw.estimation.identified) this candidate is."""
        return Effect(self.family, self.params)

    def unavailable(self, model: DeclaredModel, parts: list[RunPart]) -> str | None:
        """Why this candidate cannot be fitted to these data (None if it can)."""
        return None

    def declared(self, model: DeclaredModel) -> bool:
        """Whether the declared model has this effect already (it is then not a candidate)."""
        return self.family in model.families

    def bounds(self, model: DeclaredModel, limits: Limits) -> list[Bound]:
        """The physical range of each parameter (none: unbounded)."""
        return []

    def violations(self, current, trial) -> list[dict]:
        """Beyond its parameters' bounds, what else makes a fitted candidate implausible
        (current: the fit without it, trial: with it)."""
        return []

    @property
    def k(self) -> int:
        return len(self.params)


class ColumnEffect(Candidate):
    def columns(self, model: DeclaredModel, s: MotionSamples, part: RunPart) -> tuple[np.ndarray, np.ndarray | None]:
        """(Z, W) at the run's windows (s: window samples with instrumented pressures): N x k
        torque columns (N m per parameter unit) and the payload-proportional part (N m/kg per
        parameter unit, or None where the effect does not scale with payload)."""
        return PHYSICS[self.family].columns(model.terms, model.qs, s, model.temperature_ref_degC)


class Correction(Candidate):
    steps: tuple[float, ...] = ()  # finite-difference steps of the sensitivity, in the parameters' units

    def correct(self, full: MotionSamples, t: np.ndarray, p: np.ndarray) -> MotionSamples:
        """The run's full-rate signals corrected by parameters p (never a pressure: the
        windows keep the pressures as the firmware reads them)."""
        return PHYSICS[self.family].correct(full, t, p)


def _max_force(model: DeclaredModel, limits: Limits) -> float:
    return model.terms.lift.area_a * limits.relief_Pa


def _friction_bounds(model, limits) -> tuple[float, float]:
    """(largest Coulomb force N, largest viscous coefficient N s/m) of a sound lift cylinder."""
    f = FRICTION_FORCE_SHARE * _max_force(model, limits)
    return f, f / FRICTION_REFERENCE_SPEED_M_S


FRICTION_WHY = (f"seal friction is positive and below {100 * FRICTION_FORCE_SHARE:g} % of the lift cylinders' force at the "
                f"relief pressure (the viscous part at {FRICTION_REFERENCE_SPEED_M_S} m/s rod speed)")


class CoulombFriction(ColumnEffect):
    name, family, signal = "lift Coulomb friction", "coulomb_friction", SPEED
    physics = "a constant seal force opposing the rod's motion"

    def bounds(self, model, limits):
        return [Bound("lift_coulomb_N", 0.0, _friction_bounds(model, limits)[0], FRICTION_WHY)]


class ViscousFriction(ColumnEffect):
    name, family, signal = "lift viscous friction", "viscous_friction", SPEED
    physics = "a force proportional to the rod speed"

    def bounds(self, model, limits):
        return [Bound("lift_viscous_Ns_per_m", 0.0, _friction_bounds(model, limits)[1], FRICTION_WHY)]


class PressureFriction(ColumnEffect):
    name, family, signal = "lift pressure-dependent seal friction", "pressure_friction", PRESSURE
    physics = "seal friction growing with the pressure each chamber holds (Paper D)"

    def bounds(self, model, limits):
        why = f"a seal's friction is a positive share of its chamber's force, below {100 * 2 * FRICTION_FORCE_SHARE:g} %"
        return [Bound(p, 0.0, 2 * FRICTION_FORCE_SHARE, why) for p in self.params]


class Inertia(ColumnEffect):
    name, family = "eq. 3.15 inertia and Coriolis torques", "inertia"
    signal = Signal("theta1_ddot", "deg/s^2", 1 / DEG)
    physics = "accelerating the boom, the implement and the payload (eq. 3.15, the config's mass properties)"

    def unavailable(self, model, parts):
        return "the declared model has it" if model.qs.inertia else None

    def bounds(self, model, limits):
        return [Bound("inertia_scale", 0.5, 2.0, "the config's inertias are right within a factor of two")]


class BoomCogVsExtension(ColumnEffect):
    name, family = "boom mass whose COG moves with the lift-cylinder stroke", "boom_cog_vs_extension"
    signal = Signal("x1", "m")
    physics = ("hoses and oil riding on the boom: first moments M1 MX1 + c_x x1 and M1 MY1 + c_y x1 that grow with the "
               "stroke x1 (chapter 5: MX1(x1), MY1(x1))")

    def bounds(self, model, limits):
        c = BOOM_MASS_SHARE * model.terms.model.loader.boom.mass_kg
        why = f"hoses and oil (30 % of the boom's {model.terms.model.loader.boom.mass_kg:g} kg) moving up to 2 m per m of stroke"
        return [Bound(p, -c, c, why) for p in self.params]


class PayloadCog(ColumnEffect):
    name, family = "payload centre of gravity other than configured", "payload_cog"
    signal = Signal("payload_kg", "kg")
    physics = ("the payload sits dx along and dy across the tool frame from the implement's payload_cog_m (chapter 5: "
               "M2 MX2, M2 MY2 other than the CAD's for a load placed otherwise)")

    def bounds(self, model, limits):
        me = model.terms.model.implement.ME_m
        why = f"the payload is in the implement: within {PAYLOAD_COG_SHARE:g} x its length ME = {me:g} m of the configured point"
        return [Bound(p, -PAYLOAD_COG_SHARE * me, PAYLOAD_COG_SHARE * me, why) for p in self.params]


class PressureOffset(ColumnEffect):
    name, family = "lift pressure-transducer offset", "pressure_offset"
    physics = "a zero error of a lift pressure transducer: a constant cylinder force A dp"

    def bounds(self, model, limits):
        f = SENSOR_ACCURACY_FACTOR * limits.pressure_accuracy_Pa * model.terms.lift.area_a
        why = (f"a transducer zero within {SENSOR_ACCURACY_FACTOR:g} x its stated accuracy "
               f"({limits.pressure_accuracy_Pa / 1e5:g} bar) on the piston area")
        return [Bound("lift_force_bias_N", -f, f, why)]


class PressureGain(ColumnEffect):
    name, family, signal = "lift pressure-transducer gain", "pressure_gain", PRESSURE
    physics = "a gain error of a lift pressure transducer: the chamber's force read (1 + g) times too large"

    def bounds(self, model, limits):
        g = SENSOR_ACCURACY_FACTOR * limits.pressure_accuracy_Pa / limits.pressure_range_Pa
        why = (f"a transducer gain within {SENSOR_ACCURACY_FACTOR:g} x its stated accuracy "
               f"({limits.pressure_accuracy_Pa / 1e5:g} bar of {limits.pressure_range_Pa / 1e5:g} bar)")
        return [Bound(p, -g, g, why) for p in self.params]


class Temperature(ColumnEffect):
    """Oil viscosity falls roughly exponentially as the oil warms (the ISO VG 46 prior of
    felfw.estimation.friction, ratio(T) = exp(-k0 (T - T_ref))). The group is that law's
    first-order expansion in its slope, b(T) = b + b_law (ratio - 1) + b_slope dT ratio
    (= b exp(-k dT) with b_law = b, b_slope = -b (k - k0) to first order in k - k0), plus a
    Coulomb force changing linearly with temperature (the seals harden in the cold)."""

    name, family = "friction varying with oil temperature", "temperature"
    signal = Signal("temperature", "degC")
    physics = "the oil's viscosity (and the seals' friction) falling as the oil warms"

    def declared(self, model):
        # a declared model with the ISO VG 46 prior fixes the law's slope: fitting it is still a candidate
        return False

    def unavailable(self, model, parts):
        from felfw.identify.declared import (
            MIN_TEMPERATURE_SPREAD_DEGC,
            has_column,
            temperature_spread,
        )

        if not has_column(parts, "temperature"):
            return "the data have no temperature column"
        spread = temperature_spread(parts)
        if spread < MIN_TEMPERATURE_SPREAD_DEGC:
            return f"the oil temperature spans only {spread:.1f} degC in the calibration runs"
        return None

    def bounds(self, model, limits):
        coulomb, viscous = _friction_bounds(model, limits)
        return [Bound("coulomb_N_per_degC", -coulomb / 100.0, coulomb / 100.0, "the Coulomb force changes by at most its bound over 100 degC"),
                Bound("viscous_law_Ns_per_m", 0.0, viscous, FRICTION_WHY),
                Bound("viscous_slope_Ns_per_m_per_degC", -0.05 * viscous, 0.05 * viscous,
                      "the viscosity law's slope within 5 % per degC of the viscous bound")]

    @staticmethod
    def viscous_at(temperature_degC: float, model: DeclaredModel, viscous_Ns_per_m: float, beta) -> float:
        """The lift viscous coefficient (N s/m) the declared model plus this group give at a temperature."""
        ref = model.temperature_ref_degC or 0.0
        declared = viscous_Ns_per_m * float(oil_viscosity_ratio(temperature_degC, model.qs.temperature_ref_degC))
        ratio = float(oil_viscosity_ratio(temperature_degC, ref))
        return declared + beta[1] * (ratio - 1.0) + beta[2] * (temperature_degC - ref) * ratio


class Placebo(ColumnEffect):
    name, family = "placebo: smooth random torque", "none"
    signal = Signal("t", "s")
    physics = "no physical effect: a band-limited random signal, seeded from the run's name"

    @property
    def params(self):
        return ("placebo_Nm",)

    @property
    def units(self):
        return ("N m",)

    @property
    def kind(self):
        return "columns"

    def columns(self, model, s, part):
        dt = float(np.median(np.diff(part.t)))
        a = math.exp(-dt / PLACEBO_TIME_CONSTANT_S)
        rng = np.random.default_rng(zlib.crc32(part.file.encode()))
        w = lfilter([math.sqrt(1 - a * a)], [1.0, -a], rng.standard_normal(len(part.t)))
        return window_means(w[part.index], part.starts, part.stops)[:, None], None


class AngleOffset(Correction):
    name, family, steps = "angle-sensor zero errors", "angle_offset", (1e-3, 1e-3)
    physics = "the boom and tool angle sensors read d1, d2 too high: every angle-dependent term is evaluated at the wrong angle"

    def bounds(self, model, limits):
        why = f"an angle sensor's zero set at installation: within {ANGLE_ZERO_RAD / DEG:g} deg"
        return [Bound(p, -ANGLE_ZERO_RAD, ANGLE_ZERO_RAD, why) for p in self.params]


class AngleGain(Correction):
    name, family, steps = "angle-sensor gain errors", "angle_gain", (1e-3, 1e-3)
    physics = "the boom and tool angle sensors read (1 + g) times the angle: the error grows with the angle"

    def bounds(self, model, limits):
        why = f"an angle sensor's gain within {100 * ANGLE_GAIN:g} %"
        return [Bound(p, -ANGLE_GAIN, ANGLE_GAIN, why) for p in self.params]


class GroundInclination(Correction):
    name, family, steps = "unmeasured ground inclination", "ground_inclination", (1e-3,)
    physics = "the tractor stands nose-up by alpha more than its pitch column says: gravity turns by alpha, the cylinder geometry does not"

    def bounds(self, model, limits):
        return [Bound("pitch_offset_rad", -SLOPE_RAD, SLOPE_RAD, f"a slope a loaded tractor stands on: within {SLOPE_RAD / DEG:g} deg")]


class TimeDelay(Correction):
    name, family, steps = "pressure channels lag the angle channels", "time_delay", (0.0,)  # the chain rule (design.py)
    signal = SPEED
    physics = "a transport or filter delay between the pressure and the angle channels: the torque is matched to the wrong angle"

    def bounds(self, model, limits):
        return [Bound("pressure_lag_s", -DELAY_S, DELAY_S, f"CAN frames and transducer filters: within {1e3 * DELAY_S:g} ms")]


class _Held:
    """A family with some of its parameters held at their nominal value, zero (no error, no
    extra mass or friction), because the data cannot determine them within their physical
    range: the fit's standard deviation of each held one exceeded half its bound's width
    (``undetermined``). The classic case is the rod-side gain of pressure_gain: its column
    -l' F_b equals the declared seal friction's sign(v) l' F_b while lowering, and while lifting
    p1b sits at the few bar of the tank line, so the two trade one for one (on the RL-60, a p1b
    gain of +0.34 against a seal friction of -0.34) and only their sum is seen. The rest of the
    family is fitted; the held parameters go to the model file at zero with zero variance."""

    def __init__(self, base: Candidate, keep: tuple[int, ...], why: str) -> None:
        self.base, self.keep, self.why = base, tuple(keep), why
        self.name, self.family, self.signal, self.physics = base.name, base.family, base.signal, base.physics
        if isinstance(base, Correction):
            self.steps = tuple(base.steps[i] for i in self.keep)

    @property
    def params(self) -> tuple[str, ...]:
        return tuple(self.base.params[i] for i in self.keep)

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(self.base.units[i] for i in self.keep)

    @property
    def held(self) -> tuple[str, ...]:
        return tuple(p for i, p in enumerate(self.base.params) if i not in self.keep)

    @property
    def effect(self) -> Effect:
        return self.base.effect  # the firmware evaluates the whole family, the held parameters at zero

    def expand(self, p: np.ndarray) -> np.ndarray:
        full = np.zeros(self.base.k)
        full[list(self.keep)] = p
        return full

    def columns(self, model, s, part):
        Z, W = self.base.columns(model, s, part)
        return Z[:, self.keep], (None if W is None else W[:, self.keep])

    def correct(self, full, t, p):
        return self.base.correct(full, t, self.expand(np.asarray(p, dtype=float)))

    def unavailable(self, model, parts):
        return self.base.unavailable(model, parts)

    def declared(self, model):
        return self.base.declared(model)

    def bounds(self, model, limits):
        return [b for b in self.base.bounds(model, limits) if b.parameter in self.params]

    def violations(self, current, trial):
        return self.base.violations(current, trial)


class HeldColumns(_Held, ColumnEffect):
    pass


class HeldCorrection(_Held, Correction):
    pass


def undetermined(names: list[str], values: np.ndarray, cov: np.ndarray, bounds: list[Bound]) -> list[str]:
    """The parameters (of bounds) the fit cannot place within their physical range: standard
    deviation above half the bound's width."""
    sd = dict(zip(names, np.sqrt(np.clip(np.diag(cov), 0.0, None))))
    return [b.parameter for b in bounds if b.parameter in sd and sd[b.parameter] > 0.5 * (b.hi - b.lo)]


def hold(base: Candidate, held: list[str], why: str) -> Candidate:
    """base with the parameters named held fixed at zero (see _Held)."""
    keep = tuple(i for i, p in enumerate(base.params) if p not in held)
    return (HeldCorrection if isinstance(base, Correction) else HeldColumns)(base, keep, why)


def library() -> list[Candidate]:
    """The fixed candidate library, in the vocabulary's order."""
    return [CoulombFriction(), ViscousFriction(), PressureFriction(), Inertia(), BoomCogVsExtension(), PayloadCog(),
            PressureOffset(), PressureGain(), AngleOffset(), AngleGain(), TimeDelay(), GroundInclination(), Temperature(),
            Placebo()]


def by_family(family: str) -> Candidate:
    for c in library():
        if c.family == family:
            return c
    raise KeyError(family)
