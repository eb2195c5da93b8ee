"""The shared loader model: geometry h1/h2 round trips, lever arms, torques, eq. 3.15 consistency.

The checks are against independent computations (finite differences of lengths and of the
potential/kinetic energy of the COG positions), not against the model's own formulas.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from felfw.errors import ConfigError
from felfw.model import GRAVITY_M_PER_S2 as g
from felfw.model import LoaderModel
from tests.sim.conftest import sections


def test_rl80_lift_stroke_from_the_triangle():
    """RL-80 lift: l1 = sqrt(rA^2 + rB^2 - 2 rA rB cos(theta1 + 5 deg)) at 40 and 130 deg."""
    m = LoaderModel.from_sections(*sections("RL-80", "bucket-200"))
    l_lo = math.sqrt(0.75**2 + 1.10**2 - 2 * 0.75 * 1.10 * math.cos(math.radians(45)))
    l_hi = math.sqrt(0.75**2 + 1.10**2 - 2 * 0.75 * 1.10 * math.cos(math.radians(135)))
    assert m.lift.stroke == pytest.approx(l_hi - l_lo, rel=1e-12)
    assert m.lift.position(math.radians(40)) == pytest.approx(0.0, abs=1e-12)
    # tilt is retracted at the highest tool angle (tilt in) and longest when dumped
    assert m.tilt.position(math.radians(80)) == pytest.approx(0.0, abs=1e-12)
    assert m.tilt.position(math.radians(-40)) == pytest.approx(m.tilt.stroke, rel=1e-12)
    # areas of two 80/45 mm cylinders
    assert m.lift.area_a == pytest.approx(2 * math.pi * 0.080**2 / 4)
    assert m.lift.area_b == pytest.approx(2 * math.pi * (0.080**2 - 0.045**2) / 4)
    # tilt chamber a is the rod side (thesis notation)
    assert m.tilt.area_a == pytest.approx(2 * math.pi * (0.070**2 - 0.040**2) / 4)


def test_position_angle_round_trip(model):
    for cyl, (lo, hi) in ((model.lift, model.boom_range), (model.tilt, model.tool_range)):
        angles = np.linspace(lo, hi, 201)
        back = cyl.angle_from_position(cyl.position(angles))
        assert np.max(np.abs(back - angles)) < 1e-9
        # the float path gives the same numbers as the array path
        for a in angles[::50]:
            assert cyl.angle_from_position(cyl.position(float(a))) == pytest.approx(a, abs=1e-9)
        xs = cyl.position(angles)
        assert xs.min() >= -1e-12 and xs.max() <= cyl.stroke + 1e-12


def test_lever_is_the_derivative_of_length(model):
    eps = 1e-6
    for cyl, (lo, hi) in ((model.lift, model.boom_range), (model.tilt, model.tool_range)):
        for a in np.linspace(lo, hi, 13):
            numeric = (cyl.length(a + eps) - cyl.length(a - eps)) / (2 * eps)
            assert cyl.lever(a) == pytest.approx(numeric, rel=1e-6)
            assert cyl.length_and_lever(float(a)) == pytest.approx((cyl.length(a), cyl.lever(a)), rel=1e-12)
    # signs of loaders.md: lift lever > 0, tilt lever < 0 over the whole range
    assert np.all(model.lift.lever(np.linspace(*model.boom_range, 50)) > 0)
    assert np.all(model.tilt.lever(np.linspace(*model.tool_range, 50)) < 0)


def _cog_positions(model, th1, th2, payload):
    """World (x, z) of the boom COG and the tool+payload COG, straight from the frame definitions."""
    b = model.loader.boom
    t = model.dynamics.tool_mass(payload)
    u1, n1 = np.array([math.sin(th1), -math.cos(th1)]), np.array([math.cos(th1), math.sin(th1)])
    u2, n2 = np.array([math.sin(th1 + th2), -math.cos(th1 + th2)]), np.array([math.cos(th1 + th2), math.sin(th1 + th2)])
    boom = b.MX1_m * u1 + b.MY1_m * n1
    tool = model.loader.FM_m * u1 + t.MX * u2 + t.MY * n2
    return (b.mass_kg, boom), (t.M, tool)


def _potential(model, th1, th2, payload, pitch=0.0):
    # a nose-up pitch turns the tractor frame by +pitch in the world
    rot = np.array([[math.cos(pitch), -math.sin(pitch)], [math.sin(pitch), math.cos(pitch)]])
    return sum(m * g * (rot @ p)[1] for m, p in _cog_positions(model, th1, th2, payload))


@pytest.mark.parametrize("payload", [0.0, 600.0])
@pytest.mark.parametrize("pitch_deg", [0.0, 8.0, -5.0])
def test_gravity_is_the_gradient_of_the_potential(model, payload, pitch_deg):
    pitch, eps = math.radians(pitch_deg), 1e-6
    for th1 in np.linspace(*model.boom_range, 5):
        for th2 in np.linspace(*model.tool_range, 5):
            G1, G2 = model.dynamics.gravity(th1, th2, payload, pitch=pitch)
            dV1 = (_potential(model, th1 + eps, th2, payload, pitch) - _potential(model, th1 - eps, th2, payload, pitch)) / (2 * eps)
            dV2 = (_potential(model, th1, th2 + eps, payload, pitch) - _potential(model, th1, th2 - eps, payload, pitch)) / (2 * eps)
            assert G1 == pytest.approx(dV1, rel=1e-6, abs=1e-3)
            assert G2 == pytest.approx(dV2, rel=1e-6, abs=1e-3)


def test_gravity_regressor_reproduces_g1(model):
    th1 = np.linspace(*model.boom_range, 30)
    th2 = np.linspace(*model.tool_range, 30)
    for payload in (0.0, 450.0):
        G1, _ = model.dynamics.gravity(th1, th2, payload, pitch=0.03, roll=0.1)
        phi = model.dynamics.gravity_regressor(th1, th2, pitch=0.03, roll=0.1)
        assert np.allclose(phi.T @ model.dynamics.gravity_parameters(payload), G1, rtol=1e-12)


def test_roll_scales_the_in_plane_gravity(model):
    th1, th2 = math.radians(95), math.radians(-5)
    G1, G2 = model.dynamics.gravity(th1, th2, 300.0)
    G1r, G2r = model.dynamics.gravity(th1, th2, 300.0, roll=math.radians(10))
    assert G1r / G1 == pytest.approx(math.cos(math.radians(10)), rel=1e-12)
    assert G2r / G2 == pytest.approx(math.cos(math.radians(10)), rel=1e-12)


def test_payload_moves_the_tool_cog_by_mass_weighting(model):
    imp = model.implement
    t = model.dynamics.tool_mass(imp.max_payload_kg)
    static_moment_x = imp.mass_kg * imp.MX2_m + imp.max_payload_kg * imp.payload_cog_m[0]
    assert t.M == imp.mass_kg + imp.max_payload_kg
    assert t.M * t.MX == pytest.approx(static_moment_x)
    assert t.ZZ > imp.ZZ2_kgm2  # a point mass away from the tool's COG adds inertia


def test_mass_matrix_is_the_kinetic_energy(model):
    """0.5 dq^T A dq equals the kinetic energy of the two links (COG speed + own rotation)."""
    rng = np.random.default_rng(1)
    eps = 1e-7
    for _ in range(20):
        th1 = rng.uniform(*model.boom_range)
        th2 = rng.uniform(*model.tool_range)
        dq = rng.normal(size=2)
        (m1, p1), (m2, p2) = _cog_positions(model, th1, th2, 500.0)
        (_, p1e), (_, p2e) = _cog_positions(model, th1 + eps * dq[0], th2 + eps * dq[1], 500.0)
        v1, v2 = (p1e - p1) / eps, (p2e - p2) / eps
        t = model.dynamics.tool_mass(500.0)
        ke = 0.5 * (m1 * v1 @ v1 + model.loader.boom.ZZ1_kgm2 * dq[0] ** 2 + m2 * v2 @ v2 + t.ZZ * (dq[0] + dq[1]) ** 2)
        A11, A12, A22 = model.dynamics.mass_matrix(th2, 500.0)
        A = np.array([[A11, A12], [A12, A22]])
        assert 0.5 * dq @ A @ dq == pytest.approx(ke, rel=1e-5)


def test_coriolis_makes_adot_minus_2c_skew(model):
    """Passivity property of eq. 3.15: dA/dt - 2C is skew-symmetric."""
    eps = 1e-7
    for th2 in np.linspace(*model.tool_range, 7):
        dq = np.array([0.3, -0.7])
        Ap = np.array(model.dynamics.mass_matrix(th2 + eps * dq[1], 800.0))
        Am = np.array(model.dynamics.mass_matrix(th2 - eps * dq[1], 800.0))
        dA = (Ap - Am) / (2 * eps)
        Adot = np.array([[dA[0], dA[1]], [dA[1], dA[2]]])
        C = np.array(model.dynamics.coriolis_matrix(th2, dq[0], dq[1], 800.0))
        N = Adot - 2 * C
        assert np.allclose(N + N.T, 0.0, atol=1e-4 * np.abs(Adot).max())


def test_joint_torque_does_the_work_of_the_cylinder_force(model):
    """tau dtheta = F dl for both cylinder groups (virtual work through h1, h2)."""
    th1, th2, eps = math.radians(85), math.radians(10), 1e-6
    p1a, p1b, p2a, p2b = 120e5, 5e5, 40e5, 90e5
    tau1, tau2 = model.geometry.joint_torques(th1, th2, p1a, p1b, p2a, p2b)
    f1 = p1a * model.lift.area_a - p1b * model.lift.area_b  # extends the lift cylinder
    f2 = p2b * model.tilt.area_b - p2a * model.tilt.area_a  # extends the tilt cylinder (piston side b)
    dl1 = model.lift.length(th1 + eps) - model.lift.length(th1 - eps)
    dl2 = model.tilt.length(th2 + eps) - model.tilt.length(th2 - eps)
    assert tau1 * 2 * eps == pytest.approx(f1 * dl1, rel=1e-6)
    assert tau2 * 2 * eps == pytest.approx(f2 * dl2, rel=1e-6)


def test_required_flow_ratio_keeps_the_tool_level(model):
    """Feeding the tilt rod side r_ref times the lift rod-side flow turns theta2 by -dtheta1 (eq. 4.1-4.4)."""
    for th1 in np.linspace(model.boom_range[0] + 0.1, model.boom_range[1] - 0.1, 5):
        th2 = math.radians(90) - th1 + math.radians(2)  # tool about level
        th2 = min(max(th2, model.tool_range[0]), model.tool_range[1])
        d = -1e-5  # lowering
        q1b = model.lift.area_b * -(model.lift.position(th1 + d) - model.lift.position(th1))
        q2a = model.tilt.area_a * -(model.tilt.position(th2 - d) - model.tilt.position(th2))
        assert model.geometry.required_flow_ratio(th1, th2) == pytest.approx(q2a / q1b, rel=1e-4)


def test_kinematics_level_tool():
    m = LoaderModel.from_sections(*sections("RL-80", "bucket-200"))
    th1 = math.radians(90)
    th2 = m.kinematics.theta2_for_gamma(0.0, th1)
    assert m.kinematics.gamma(th1, th2) == pytest.approx(0.0)
    # boom horizontal, tool pointing straight down (theta1 + theta2 = 0): E is ME below the pivot
    assert m.kinematics.tool_height(th1, -th1) == pytest.approx(2.20 - 0.90)
    assert m.kinematics.tool_reach(th1, -th1) == pytest.approx(2.60)


def test_bad_sections_name_the_key():
    lo, im = sections("RL-80", "bucket-200")
    bad = dict(lo, lift_cylinder=dict(lo["lift_cylinder"], bore_m=80))
    with pytest.raises(ConfigError, match=r"loader\.lift_cylinder\.bore_m = 80: expected metres"):
        LoaderModel.from_sections(bad, im)
    missing = {k: v for k, v in im.items() if k != "ME_m"}
    with pytest.raises(ConfigError, match=r"implement\.ME_m: missing"):
        LoaderModel.from_sections(lo, missing)
    skew = dict(lo, boom_angle_range_deg=[130, 40])
    with pytest.raises(ConfigError, match=r"boom_angle_range_deg"):
        LoaderModel.from_sections(skew, im)


def test_fused_joint_terms_equal_the_separate_terms(model):
    from felfw.model import gravity_components

    rng = np.random.default_rng(3)
    for _ in range(10):
        th1, th2 = rng.uniform(*model.boom_range), rng.uniform(*model.tool_range)
        w1, w2 = rng.normal(size=2)
        pitch, roll = rng.normal(scale=0.1, size=2)
        payload = float(rng.uniform(0, model.full_scale_kg))
        gz, gx = gravity_components(pitch, roll)
        got = model.dynamics.joint_terms(th1, th2, w1, w2, model.dynamics.tool_mass(payload), gz, gx)
        want = (*model.dynamics.mass_matrix(th2, payload), *model.dynamics.coriolis_torques(th2, w1, w2, payload),
                *model.dynamics.gravity(th1, th2, payload, pitch, roll))
        assert got == pytest.approx(want, rel=1e-12, abs=1e-9)
