"""Pressure-based cylinder friction (Paper D, designed here from first principles).

The thesis only summarises Paper D: a friction term proportional to the chamber pressures,
opposing the velocity, added to the quasi-static model. The design chosen here:

A cylinder's seal friction is mostly the seals' contact pressure times their sliding area, and
the contact pressure rises with the pressure the seal holds: the rod seal sees chamber b, the
piston seal sees both chambers. So the friction force is affine in the chamber pressures and
opposes the rod velocity v:

    F_fr = sign(v) (F_c + mu_a p_a A_a n + mu_b p_b A_b n) + b v          (N)

with F_c the pressure-free Coulomb part (N), mu_a, mu_b dimensionless fractions of each
chamber's force n p A (n cylinders in parallel), and b a viscous coefficient (N s/m). It is
linear in (F_c, mu_a, mu_b, b), so the calibration identifies it with the boom COG by least
squares. At the joint it becomes tau_fr = F_fr dl/dtheta and v = dl/dtheta theta_dot.

Using the measured pressures matters: the friction grows with the payload (a heavier load
needs a higher p_a), which a constant Coulomb term cannot represent, and this is what limits
the Paper C model (no friction) to ~5 % FS in the thesis.
"""

from __future__ import annotations

import math

import numpy as np

FRICTION_PARAMETERS = ("coulomb_N", "mu_a", "mu_b", "viscous_Ns_per_m")

# The viscous part follows the oil's viscosity, which falls roughly exponentially with
# temperature. ISO VG 46 hydraulic oil (the usual tractor oil class): 46 cSt at 40 degC and
# 6.8 cSt at 100 degC, i.e. ln(46/6.8)/60 = 0.032 per degC. The calibration's fit holds at its
# own mean oil temperature; this prior carries it to other temperatures when the data have a
# temperature column (a calibration at one temperature cannot identify the slope itself).
OIL_VISCOSITY_PER_DEGC = math.log(46.0 / 6.8) / 60.0


def oil_viscosity_ratio(temperature_degC, reference_degC: float | None):
    """Viscosity at temperature_degC relative to reference_degC (1 where either is unknown)."""
    if reference_degC is None:
        return 1.0
    if isinstance(temperature_degC, float) and math.isnan(temperature_degC):
        return 1.0  # one sample without an oil temperature (online, most machines): as below, without numpy
    ratio = np.exp(-OIL_VISCOSITY_PER_DEGC * (np.asarray(temperature_degC, dtype=float) - reference_degC))
    ratio = np.where(np.isfinite(ratio), ratio, 1.0)
    return float(ratio) if np.ndim(ratio) == 0 else ratio


def friction_columns(
    lever_m, chamber_force_a_N, chamber_force_b_N, joint_speed_rad_s, viscosity_ratio=1.0, deadband_rad_s: float = 0.0
):
    """Regressor columns (N m per unit parameter) of the friction torque, in the order of
    FRICTION_PARAMETERS; without the viscous one when viscosity_ratio is None.

    lever_m: |dl/dtheta| (m/rad); chamber_force_*_N: n p A of each chamber (N);
    joint_speed_rad_s: the joint speed whose sign the friction opposes; viscosity_ratio: the
    oil's viscosity relative to the calibration's (oil_viscosity_ratio). Inside
    +-deadband_rad_s the joint counts as still: a still seal's friction is somewhere inside its
    static band, not on either side, so it gets no column (the caller keeps such samples out
    of fits where that matters).
    """
    v = joint_speed_rad_s
    if isinstance(v, float) or np.ndim(v) == 0:  # np.ndim of a float costs ~1 us (an exception, an array)
        return np.array(friction_terms(lever_m, chamber_force_a_N, chamber_force_b_N, v, viscosity_ratio, deadband_rad_s),
                        dtype=float)
    s = np.where(np.abs(v) > deadband_rad_s, np.sign(v), 0.0)
    cols = [s * lever_m, s * lever_m * chamber_force_a_N, s * lever_m * chamber_force_b_N]
    if viscosity_ratio is not None:
        cols.append(viscosity_ratio * lever_m * lever_m * v)  # b v dl/dtheta, v = dl/dtheta theta_dot
    return np.stack(np.broadcast_arrays(*cols), axis=-1)


def friction_terms(lever_m: float, chamber_force_a_N: float, chamber_force_b_N: float, joint_speed_rad_s: float,
                   viscosity_ratio: float | None = 1.0, deadband_rad_s: float = 0.0) -> list[float]:
    """friction_columns of one sample as a list of floats (the online regression's; plain floats
    are ~10x faster than numpy here): the same products in the same order, so the same bits."""
    v = joint_speed_rad_s
    s = (1.0 if v > 0 else -1.0) if abs(v) > deadband_rad_s else 0.0
    sl = s * lever_m
    cols = [sl, sl * chamber_force_a_N, sl * chamber_force_b_N]
    if viscosity_ratio is not None:
        cols.append(viscosity_ratio * lever_m * lever_m * v)  # b v dl/dtheta, v = dl/dtheta theta_dot
    return cols


# Below a few mm/s of rod speed a seal's friction rises from its Coulomb level towards its
# breakaway force (the Stribeck effect: the lubricating film thins). Hydraulic cylinder seals
# have Stribeck speeds of a few mm/s; 5 mm/s is the middle of that range, and the fit is not
# sensitive to it (docs/payload.md "The moment method": 5, 10 and 20 mm/s weigh alike within
# 0.1 % FS at p95 of a fleet). A slow lift (~1 deg/s of boom, ~5 mm/s of rod) sits inside it.
STRIBECK_SPEED_M_PER_S = 0.005


def stribeck_column(lever_m, joint_speed_rad_s, deadband_rad_s: float = 0.0):
    """The regressor (N m per N) of the friction that exceeds the Coulomb level at low speed,
    Tustin's form sign(v) exp(-|v| / v_s) with v = dl/dtheta theta_dot the rod speed (m/s):
    its parameter is the extra breakaway force at standstill, N (sign as friction_columns')."""
    v = joint_speed_rad_s
    if isinstance(v, float) or np.ndim(v) == 0:
        if abs(v) <= deadband_rad_s:
            return 0.0
        return (1.0 if v > 0 else -1.0) * lever_m * math.exp(-abs(lever_m * v) / STRIBECK_SPEED_M_PER_S)
    s = np.where(np.abs(v) > deadband_rad_s, np.sign(v), 0.0)
    return s * lever_m * np.exp(-np.abs(lever_m * v) / STRIBECK_SPEED_M_PER_S)
