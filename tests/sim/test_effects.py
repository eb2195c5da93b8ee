"""Hidden effects of the plant (the firmware's model does not declare them), each measured against
its own physical formula, and the driver's CSV profile."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.params import BoomExtraMass, OilTemperatureEffect, PlantParams
from sim.profiles import parse_profile
from tests.sim.conftest import plant_for, simulate

DEG = math.pi / 180.0


def _lift_force(params: PlantParams, temperature=40.0):
    """Mean lift-cylinder hydraulic force and rod speed in a steady lift, and the pressure sum."""
    plant = plant_for("RL-80", "bucket-200", params)
    plant.reset(60 * DEG, 20 * DEG, payload_kg=600.0)
    plant.inputs.temperature = temperature
    simulate(plant, 1.5, u1=0.8, rpm=2000.0)
    lift = plant.model.lift
    F, v, psum, G = [], [], [], []
    for _ in range(50):
        simulate(plant, 0.01)
        F.append(lift.extending_force(plant.p1a, plant.p1b))
        v.append(lift.lever(plant.theta1) * plant.w1)
        psum.append(plant.p1a + plant.p1b)
        G.append(plant.model.dynamics.gravity(plant.theta1, plant.theta2, 600.0)[0] / lift.lever(plant.theta1))
    return np.mean(F), np.mean(v), np.mean(psum), np.mean(G)


def test_seal_friction_adds_f0_plus_k_times_the_pressure_sum():
    base = PlantParams()
    F0, v0, _, G0 = _lift_force(base)
    with_seal = base.model_copy(update={"friction": base.friction.model_copy(update={"seal": True})})
    F1, v1, psum, G1 = _lift_force(with_seal)
    lift = base.friction.lift
    expected = lift.seal_F0_N + lift.seal_k_m2 * psum  # tanh(v/v0) = 1 at these rod speeds
    # the extra hydraulic force needed is the seal friction (the gravity load is the same pose +- a little)
    assert (F1 - G1) - (F0 - G0) == pytest.approx(expected, rel=0.05)
    assert v0 > 0.02 and v1 > 0.02


def test_cold_oil_raises_the_viscous_friction():
    eff = PlantParams(oil_temperature=OilTemperatureEffect(enabled=True))
    Fw, vw, _, Gw = _lift_force(eff, temperature=40.0)
    Fc, vc, _, Gc = _lift_force(eff, temperature=0.0)
    b = eff.friction.lift.viscous_N_s_per_m
    coulomb = eff.friction.lift.coulomb_N
    # at the reference temperature the friction is Coulomb + b v; at 0 degC the viscous part is e^(0.03*40) = 3.3x
    assert Fw - Gw == pytest.approx(coulomb + b * vw, rel=0.05)
    assert Fc - Gc == pytest.approx(coulomb + b * math.exp(0.03 * 40) * vc, rel=0.05)


def test_extra_boom_mass_holds_more_pressure_and_moves_with_extension():
    extra = BoomExtraMass(enabled=True, mass_kg=60.0, along_m=0.7, across_m=0.0, along_per_m_x1=0.6)
    for th1_deg in (50.0, 110.0):
        plain = plant_for("RL-80", "bucket-200")
        heavy = plant_for("RL-80", "bucket-200", PlantParams(boom_extra_mass=extra))
        for p in (plain, heavy):
            p.reset(th1_deg * DEG, 0.0)
        lift = plain.model.lift
        th1 = th1_deg * DEG
        dtau = (lift.extending_force(heavy.p1a, heavy.p1b) - lift.extending_force(plain.p1a, plain.p1b)) * lift.lever(th1)
        along = 0.7 + 0.6 * lift.position(th1)
        assert dtau == pytest.approx(60.0 * 9.81 * along * math.sin(th1), rel=1e-9)


def test_a_nose_up_slope_loads_the_loader_as_if_its_links_were_turned_up():
    """Pitching the tractor by +p turns every link by +p in the world: the held pressures on a
    slope are those of the level loader with theta1 + p (same theta2)."""
    on_slope = plant_for("RL-80", "bucket-200")
    turned = plant_for("RL-80", "bucket-200")
    for th1_deg, th2_deg in ((60.0, 20.0), (110.0, -30.0)):
        on_slope.reset(th1_deg * DEG, th2_deg * DEG, payload_kg=500.0, pitch=8 * DEG)
        turned.reset((th1_deg + 8) * DEG, th2_deg * DEG, payload_kg=500.0)
        lever_ratio = turned.model.lift.lever((th1_deg + 8) * DEG) / on_slope.model.lift.lever(th1_deg * DEG)
        f_slope = on_slope.model.lift.extending_force(on_slope.p1a, on_slope.p1b)
        f_turned = turned.model.lift.extending_force(turned.p1a, turned.p1b)
        assert f_slope == pytest.approx(f_turned * lever_ratio, rel=1e-9)
    # a side roll only shortens the in-plane gravity: cos(roll)
    on_slope.reset(90 * DEG, 0.0, payload_kg=500.0)
    level = on_slope.model.lift.extending_force(on_slope.p1a, on_slope.p1b)
    on_slope.reset(90 * DEG, 0.0, payload_kg=500.0, roll=12 * DEG)
    rolled = on_slope.model.lift.extending_force(on_slope.p1a, on_slope.p1b)
    assert rolled / level == pytest.approx(math.cos(12 * DEG), rel=1e-9)


def test_csv_driver_profile(tmp_path):
    f = tmp_path / "joy.csv"
    f.write_text("t,value\n0,0\n1,0.5\n2,0.5\n3,-1\n")
    p = parse_profile({"csv": "joy.csv"}, "driver.joy_boom", tmp_path)
    assert p.value(0.5) == pytest.approx(0.25) and p.value(1.5) == 0.5 and p.value(2.5) == pytest.approx(-0.25)
    assert p.value(10.0) == -1.0
    bad = tmp_path / "bad.csv"
    bad.write_text("t,value\n0,0\n2,x\n")
    from felfw.errors import ConfigError

    with pytest.raises(ConfigError, match=r"bad.csv: line 3: expected two numbers t,value"):
        parse_profile({"csv": str(bad)}, "driver.joy_boom")
