"""The vector-Lyapunov tuning (thesis 4.3.2, Paper B; derivation in docs/esl.md)."""

import math

import numpy as np
import pytest

from felfw.config import load_config
from felfw.control.operating_point import Metering, ValveStack, section_point, supply_pressure
from felfw.control.self_levelling import ModeSchedule, SelfLevelling
from felfw.control.tilt_controllers import ProposedController, ProposedGains
from felfw.control.tuning import ProposedParameters, tune_config, ultimate_bound
from felfw.control.valve import TiltValveMap

from .plant312 import Plant312, run_loop


@pytest.fixture(scope="module")
def rl80():
    cfg = load_config(loader="RL-80", implement="bucket-200")
    return cfg, tune_config(cfg, 0.5)


def test_operating_point_obeys_force_balance_and_continuity(rl80):
    cfg, _ = rl80
    stack = ValveStack.from_section(cfg.section_dict("hydraulics"))
    m = Metering(area_in=5.2e-3, area_out=7.7e-3, c_in=stack.supply_to_a, c_out=stack.b_to_tank, force=20e3)
    ps = supply_pressure([m], stack)
    p = section_point(m, ps, stack)
    assert p.p_in * m.area_in - p.p_out * m.area_out == pytest.approx(m.force, rel=1e-9)
    q_in = m.c_in * math.sqrt(ps - p.p_in)
    q_out = m.c_out * math.sqrt(p.p_out - stack.tank_pressure)
    assert q_in / m.area_in == pytest.approx(q_out / m.area_out, rel=1e-9)  # one piston speed
    assert ps - p.p_in == pytest.approx(stack.margin, rel=1e-9)  # this section sets the compensator


def test_tilt_in_speed_is_set_by_the_compensator_margin(rl80):
    # lowering: the tilt's meter-in pressure is the highest load, so the compensator holds the
    # margin across its inlet and the tilt-in speed is c_sa sqrt(margin) / A2a whatever the load;
    # the bounds only widen by the coefficient/margin uncertainty and the relief corner
    cfg, res = rl80
    stack = ValveStack.from_section(cfg.section_dict("hydraulics"))
    from felfw.model import LoaderModel

    tilt = LoaderModel.from_config(cfg).tilt
    nominal = stack.supply_to_a * math.sqrt(stack.margin) / tilt.area_a
    lo, hi = res.bounds["lowering"].speed
    assert lo < nominal < hi
    assert hi / lo < 1.7
    # tilt out while lifting: supply pressure follows the lift, the load varies the speed far more
    lo2, hi2 = res.bounds["lifting"].speed
    assert hi2 / lo2 > 2.0
    assert res.bounds["lowering"].eta[0] > 0 and res.bounds["lowering"].phi[0] > 0


def test_tighter_bound_needs_more_gain(rl80):
    cfg, _ = rl80
    loose, tight = tune_config(cfg, 2.0), tune_config(cfg, 0.8)
    assert loose.feasible and tight.feasible
    assert loose.guaranteed["lowering"].bound + loose.noise_band <= math.radians(2.0)
    assert tight.guaranteed["lowering"].bound + tight.noise_band <= math.radians(0.8)
    gain = lambda p: p.k * p.observer_bandwidth  # noqa: E731  the product sets the residual 2 d'/(k w)
    assert gain(tight.parameters) > gain(loose.parameters)


def test_unreachable_bound_is_reported_not_faked(rl80):
    cfg, _ = rl80
    res = tune_config(cfg, 0.01)
    assert not res.feasible
    assert "no parameters reach" in res.notes[0]
    assert math.degrees(res.guaranteed["lowering"].bound + res.noise_band) > 0.01


@pytest.mark.parametrize("gain_factor", [1.0 - 0.255, 1.0 + 0.255])
def test_bound_holds_on_the_first_order_model(rl80, gain_factor):
    # the worst of D on eq. 3.12: valve gain at either end of its bounds and drifting at the
    # bounded rate, boom lowering at the domain's rate and accelerating at the bounded rate.
    # No noise and a negligible spool lag: the model the bound is derived for.
    _, res = rl80
    b = res.bounds["lowering"]
    assert b.uncertainty == pytest.approx(0.255, abs=0.01)
    par = ProposedParameters(6.0, 20.0, 0.0, 0.002)
    bound = ultimate_bound(par, b).bound
    assert math.isfinite(bound)
    arm = 0.38
    valve = TiltValveMap(lambda th2: arm, b.nominal_speed, b.nominal_speed, (-0.27, 0.22))
    law = ProposedController(0.01, ProposedGains(k=par.k, observer_bandwidth=par.observer_bandwidth, rho=0.0), 1e-3)
    esl = SelfLevelling({"proposed": law}, ModeSchedule(), valve, 0.01)
    w0, acc, drift = b.boom_rate, b.boom_accel, b.gain_rate
    # boom rate oscillates around -0.85 w0 with peak acceleration acc; gain drifts at `drift`
    wa = 0.1 * w0
    freq = acc / wa
    boom = lambda t: -0.85 * w0 + wa * math.sin(freq * t) if t > 1 else -0.85 * w0 * t  # noqa: E731
    drift_amp = 0.05
    gain = lambda t: gain_factor * (1 + drift_amp * math.sin(drift / drift_amp * t))  # noqa: E731
    rate = b.nominal_speed / arm
    plant = Plant312(rate_in=rate, rate_out=rate, tau=1e-3, gain=gain)
    out = run_loop(esl, plant, boom, duration=20.0)
    steady = np.abs(out.window(5, 20)).max()
    assert steady <= bound
    assert steady > 0.05 * bound  # the bound is conservative, not vacuous
