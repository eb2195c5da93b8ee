"""The fixed library of candidate effects: one group per physical effect, fixed before any data
are seen, each carrying one family of the vocabulary below.

Two kinds:

- A *column* effect adds torque that is linear in its parameters beta: y = X theta + m r +
  (Z + m W) beta, with Z payload-free and W the payload-proportional part (N m per unit of
  beta and N m/kg per unit of beta). Friction, offsets, gains, masses are of this kind.
- A *correction* is an error in a measured signal (an angle sensor's zero, the ground's
  inclination, a channel's delay): its parameters say how to correct the signals, and the
  declared model is evaluated on the corrected signals. Its columns are the sensitivity of the
  model's residual to the parameters at the current fit (felfw.identify.design), so it ranks
  with the column effects, and the refit applies it exactly.

Every candidate also names the signal its effect shows against (for the conditional means
and the residual-vs-signal figures).

Physics of each group (tau = torque at the boom joint, l' = dl1/dtheta1 the lift lever arm,
v = dtheta1/dt, F_a = n p1a A1a and F_b = n p1b A1b the chamber forces):

  coulomb_friction      sign(v) l'                       a constant seal force against the motion
  viscous_friction      l'^2 v                           force proportional to the rod speed
  pressure_friction     sign(v) l' F_a, sign(v) l' F_b   seal force growing with each chamber's pressure (Paper D)
  inertia               eq. 3.15 A theta'' + C theta'    accelerating the boom, tool and payload
  boom_cog_vs_extension x1 g s1                          a boom mass (hoses, oil) whose COG moves along the boom with the stroke x1
  pressure_offset       l'                               a constant pressure-transducer zero error (a force bias)
  pressure_gain         l' F_a, -l' F_b                  a pressure-transducer gain error on each chamber
  temperature           sign(v) l' dT, l'^2 v (r - 1), l'^2 v dT r   friction following the oil's viscosity r(T) (felfw.estimation.friction's law, slope fitted)
  angle_offset          d1, d2                           zero errors of the boom and tool angle sensors (correction)
  ground_inclination    alpha                            the tractor stands on an unmeasured slope (correction of pitch)
  time_delay            tau_s                            the pressure channels lag the angle channels (correction)
  none                  a smooth random signal           the placebo: what fitting noise alone gives; never a physical effect
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.signal import lfilter

from felfw.estimation.friction import friction_columns, oil_viscosity_ratio
from felfw.estimation.quasi_static import MotionSamples
from felfw.identify.declared import window_means

if TYPE_CHECKING:  # pragma: no cover
    from felfw.identify.declared import DeclaredModel, RunPart

FAMILIES = (
    "coulomb_friction", "viscous_friction", "pressure_friction", "inertia", "boom_cog_vs_extension", "pressure_offset",
    "pressure_gain", "angle_offset", "time_delay", "ground_inclination", "temperature", "none",
)
# The placebo's correlation time: as slow as the slowest real effect within a run (s).
PLACEBO_TIME_CONSTANT_S = 1.0
DEG = math.pi / 180.0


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
        return np.asarray(getattr(s, self.name), dtype=float) * self.factor


SPEED = Signal("theta1_dot", "deg/s", 1 / DEG)
ANGLE = Signal("theta1", "deg", 1 / DEG)


class Candidate:
    name: str = ""
    family: str = ""
    params: tuple[str, ...] = ()
    units: tuple[str, ...] = ()
    signal: Signal = ANGLE
    kind = "columns"
    physics = ""

    def unavailable(self, model: DeclaredModel, parts: list[RunPart]) -> str | None:
        """Why this candidate cannot be fitted to these data (None if it can)."""
        return None

    @property
    def k(self) -> int:
        return len(self.params)


class ColumnEffect(Candidate):
    kind = "columns"

    def columns(self, model: DeclaredModel, s: MotionSamples, part: RunPart) -> tuple[np.ndarray, np.ndarray | None]:
        """(Z, W) at the run's windows (s: window samples with instrumented pressures): N x k torque columns (N m per parameter unit) and the payload-proportional
        part (N m/kg per parameter unit, or None where the effect does not scale with payload)."""
        raise NotImplementedError


class Correction(Candidate):
    kind = "correction"
    steps: tuple[float, ...] = ()  # finite-difference steps of the sensitivity, in the parameters' units

    def correct(self, full: MotionSamples, t: np.ndarray, p: np.ndarray) -> MotionSamples:
        """The run's full-rate signals corrected by parameters p (never a pressure: the
        windows keep the measured pressures' medians)."""
        raise NotImplementedError


def _lift(model: DeclaredModel, s: MotionSamples):
    terms = model.terms
    lever = terms.lift_lever_arm(s.theta1)
    return lever, terms.lift.area_a * s.p1a, terms.lift.area_b * s.p1b


def _friction(model: DeclaredModel, s: MotionSamples) -> np.ndarray:
    """The lift cylinder's friction columns (coulomb, mu_a, mu_b, viscous) as the declared model
    scales its viscous part (the oil viscosity prior when it has one)."""
    lever, fa, fb = _lift(model, s)
    visc = oil_viscosity_ratio(s.temperature, model.qs.temperature_ref_degC)
    return friction_columns(lever, fa, fb, s.theta1_dot, visc)


class CoulombFriction(ColumnEffect):
    name, family, params, units, signal = "lift Coulomb friction", "coulomb_friction", ("lift_coulomb_N",), ("N",), SPEED
    physics = "a constant seal force opposing the rod's motion"

    def columns(self, model, s, part):
        return _friction(model, s)[:, 0:1], None


class ViscousFriction(ColumnEffect):
    name, family, params, units, signal = "lift viscous friction", "viscous_friction", ("lift_viscous_Ns_per_m",), ("N s/m",), SPEED
    physics = "a force proportional to the rod speed"

    def columns(self, model, s, part):
        return _friction(model, s)[:, 3:4], None


class PressureFriction(ColumnEffect):
    name, family, params, units = "lift pressure-dependent seal friction", "pressure_friction", ("lift_mu_a", "lift_mu_b"), ("1", "1")
    signal = Signal("p1a", "bar", 1e-5)
    physics = "seal friction growing with the pressure each chamber holds (Paper D)"

    def columns(self, model, s, part):
        return _friction(model, s)[:, 1:3], None


class Inertia(ColumnEffect):
    name, family, params, units = "eq. 3.15 inertia and Coriolis torques", "inertia", ("inertia_scale",), ("1",)
    signal = Signal("theta1_ddot", "deg/s^2", 1 / DEG)
    physics = "accelerating the boom, the implement and the payload (eq. 3.15, the config's mass properties)"

    def unavailable(self, model, parts):
        return "the declared model has it" if model.qs.inertia else None

    def columns(self, model, s, part):
        d1, d2, d1_kg, d2_kg = model.terms.dynamic_torques(s.theta2, s.theta1_dot, s.theta2_dot, s.theta1_ddot, s.theta2_ddot)
        if model.qs.method == "moment":  # the moment method's torque is tau1 - tau2
            d1, d1_kg = d1 - d2, d1_kg - d2_kg
        return np.asarray(d1)[:, None], np.asarray(d1_kg)[:, None]  # tau = ... + D + m dD/dm


class BoomCogVsExtension(ColumnEffect):
    name, family = "boom mass whose COG moves with the lift-cylinder stroke", "boom_cog_vs_extension"
    params, units = ("moving_mass_along_kg",), ("kg",)  # mass x its COG's shift along the boom per m of stroke
    signal = Signal("x1", "m")
    physics = "hoses and oil riding on the boom: a first moment of mass M1 MX1 + c x1 that grows with the stroke x1 (the COG moves along the boom)"

    def columns(self, model, s, part):
        x1 = model.terms.lift.position(s.theta1)
        phi = model.terms.gravity_columns(s.theta1, s.theta2, s.pitch, s.roll)
        return (x1 * phi[3])[:, None], None


class PressureOffset(ColumnEffect):
    name, family, params, units = "lift pressure-transducer offset", "pressure_offset", ("lift_force_bias_N",), ("N",)
    physics = "a zero error of a lift pressure transducer: a constant cylinder force A dp"

    def columns(self, model, s, part):
        lever, _, _ = _lift(model, s)
        return np.asarray(lever)[:, None], None


class PressureGain(ColumnEffect):
    name, family, params, units = "lift pressure-transducer gain", "pressure_gain", ("p1a_gain_error", "p1b_gain_error"), ("1", "1")
    signal = Signal("p1a", "bar", 1e-5)
    physics = "a gain error of a lift pressure transducer: the chamber's force read (1 + g) times too large"

    def columns(self, model, s, part):
        lever, fa, fb = _lift(model, s)
        return np.stack([lever * fa, -lever * fb], axis=-1), None


class Temperature(ColumnEffect):
    """Oil viscosity falls roughly exponentially as the oil warms (the ISO VG 46 prior of
    felfw.estimation.friction, ratio(T) = exp(-k0 (T - T_ref))). The group is that law's
    first-order expansion in its slope, b(T) = b + b_law (ratio - 1) + b_slope dT ratio
    (= b exp(-k dT) with b_law = b, b_slope = -b (k - k0) to first order in k - k0), plus a
    Coulomb force changing linearly with temperature (the seals harden in the cold)."""

    name, family = "friction varying with oil temperature", "temperature"
    params = ("coulomb_N_per_degC", "viscous_law_Ns_per_m", "viscous_slope_Ns_per_m_per_degC")
    units = ("N/degC", "N s/m", "N s/m/degC")
    signal = Signal("temperature", "degC")
    physics = "the oil's viscosity (and the seals' friction) falling as the oil warms"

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

    def columns(self, model, s, part):
        lever, fa, fb = _lift(model, s)
        fc = friction_columns(lever, fa, fb, s.theta1_dot, 1.0)
        ref = model.temperature_ref_degC or 0.0
        dT = s.temperature - ref
        ratio = oil_viscosity_ratio(s.temperature, ref)
        return np.stack([fc[:, 0] * dT, fc[:, 3] * (ratio - 1.0), fc[:, 3] * dT * ratio], axis=-1), None

    @staticmethod
    def viscous_at(temperature_degC: float, model: DeclaredModel, viscous_Ns_per_m: float, beta) -> float:
        """The lift viscous coefficient (N s/m) the declared model plus this group give at a temperature."""
        ref = model.temperature_ref_degC or 0.0
        declared = viscous_Ns_per_m * float(oil_viscosity_ratio(temperature_degC, model.qs.temperature_ref_degC))
        ratio = float(oil_viscosity_ratio(temperature_degC, ref))
        return declared + beta[1] * (ratio - 1.0) + beta[2] * (temperature_degC - ref) * ratio


class Placebo(ColumnEffect):
    name, family, params, units = "placebo: smooth random torque", "none", ("placebo_Nm",), ("N m",)
    signal = Signal("t", "s")
    physics = "no physical effect: a band-limited random signal, seeded from the run's name"

    def columns(self, model, s, part):
        dt = float(np.median(np.diff(part.t)))
        a = math.exp(-dt / PLACEBO_TIME_CONSTANT_S)
        rng = np.random.default_rng(zlib.crc32(part.file.encode()))
        w = lfilter([math.sqrt(1 - a * a)], [1.0, -a], rng.standard_normal(len(part.t)))
        return window_means(w[part.index], part.starts, part.stops)[:, None], None


class AngleOffset(Correction):
    name, family = "angle-sensor zero errors", "angle_offset"
    params, units, steps = ("theta1_offset_rad", "theta2_offset_rad"), ("rad", "rad"), (1e-3, 1e-3)
    physics = "the boom and tool angle sensors read d1, d2 too high: every angle-dependent term is evaluated at the wrong angle"

    def correct(self, full, t, p):
        return replace(full, theta1=full.theta1 - p[0], theta2=full.theta2 - p[1])


class GroundInclination(Correction):
    name, family = "unmeasured ground inclination", "ground_inclination"
    params, units, steps = ("pitch_offset_rad",), ("rad",), (1e-3,)
    physics = "the tractor stands nose-up by alpha more than its pitch column says: gravity turns by alpha, the cylinder geometry does not"

    def correct(self, full, t, p):
        return replace(full, pitch=full.pitch + p[0])


class TimeDelay(Correction):
    name, family = "pressure channels lag the angle channels", "time_delay"
    params, units, steps = ("pressure_lag_s",), ("s",), (0.0,)  # sensitivity by the chain rule (design.py)
    signal = SPEED
    physics = "a transport or filter delay between the pressure and the angle channels: the torque is matched to the wrong angle"

    def correct(self, full, t, p):
        from felfw.identify.declared import shifted

        return shifted(full, t, float(p[0]))


def library() -> list[Candidate]:
    """The fixed candidate library, in the vocabulary's order."""
    return [CoulombFriction(), ViscousFriction(), PressureFriction(), Inertia(), BoomCogVsExtension(), PressureOffset(),
            PressureGain(), AngleOffset(), TimeDelay(), GroundInclination(), Temperature(), Placebo()]


def by_family(family: str) -> Candidate:
    for c in library():
        if c.family == family:
            return c
    raise KeyError(family)
