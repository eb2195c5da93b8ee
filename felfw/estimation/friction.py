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

import numpy as np

FRICTION_PARAMETERS = ("coulomb_N", "mu_a", "mu_b", "viscous_Ns_per_m")


def friction_columns(
    lever_m, chamber_force_a_N, chamber_force_b_N, joint_speed_rad_s, viscous: bool = True, deadband_rad_s: float = 0.0
):
    """Regressor columns (N m per unit parameter) of the friction torque, in the order of
    FRICTION_PARAMETERS (without the last one when viscous is False).

    lever_m: |dl/dtheta| (m/rad); chamber_force_*_N: n p A of each chamber (N);
    joint_speed_rad_s: the joint speed whose sign the friction opposes. Inside
    +-deadband_rad_s the joint counts as still: a still seal's friction is somewhere inside its
    static band, not on either side, so it gets no column (the caller keeps such samples out
    of fits where that matters).
    """
    v = joint_speed_rad_s
    if np.ndim(v) == 0:  # one sample (online): plain floats are ~10x faster than numpy here
        s = (1.0 if v > 0 else -1.0) if abs(v) > deadband_rad_s else 0.0
    else:
        s = np.where(np.abs(v) > deadband_rad_s, np.sign(v), 0.0)
    cols = [s * lever_m, s * lever_m * chamber_force_a_N, s * lever_m * chamber_force_b_N]
    if viscous:
        cols.append(lever_m * lever_m * v)  # b v dl/dtheta, v = dl/dtheta theta_dot
    if np.ndim(v) == 0:
        return np.array(cols, dtype=float)
    return np.stack(np.broadcast_arrays(*cols), axis=-1)
