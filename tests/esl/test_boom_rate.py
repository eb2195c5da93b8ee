"""The boom rate from the lift valve's flow (felfw.control.boom_rate, lift_metering) against the
simulator's true boom rate, and against the angle's high-gain observer alone."""

import dataclasses
import math

import numpy as np
import pytest

from felfw.cli.esl import controller_plugins
from felfw.control.boom_rate import ValveFlowBoomRate
from felfw.control.differentiators import HighGainObserver
from felfw.control.lift_metering import LiftMetering
from felfw.model import LoaderModel
from felfw.runtime import run_stepped
from sim.runs import sim_config

DT = 0.01
K1 = 10.16  # 1/s: the tuning's boom-rate gain on RL-80 (below the boom mode)


@pytest.fixture(scope="module")
def runs():
    """Measured theta1 and p1a, the lift command and the true boom rate of two firmware runs (ESL
    without the slope lead and without the boom mode's damping, felfw.control.boom_damping: the
    runs the figures below were measured on; the estimates here are the lift valve's, whatever the
    tilt does, but the damped tilt takes the oil spring's swing out of the bursts the estimates
    are judged on: the flow alone then reads the first burst at 0.84 of the true rate, the
    others at 0.95)."""
    out = {}
    esl = {"boom_rate_accel_lead_s": 0.0, "boom_damping_gain": 0.0}
    plugins = controller_plugins("proposed", params=esl, flow_limit=True)
    # the flow limiter's follow margin off: it slows a full bucket's pulses (RL-80 lower-pulsed:
    # the observer alone 5.6 -> 4.1 deg/s RMS, the valve model 2.4 -> 2.5), and the estimator is
    # judged on the fastest pulses a lever gives (the margin is LIVE, and 0 on the dealer's runs)
    plugins["flow_limit"]["params"] = {"follow_margin": 0.0}
    for scenario, seconds in (("lower-pulsed", 6.0), ("lower-medium", 10.0)):
        cfg = sim_config("RL-80", "bucket-200", scenario, payload="full", controllers=plugins)
        r = run_stepped(cfg, seconds, record=["theta1", "u1", "p1a", "theta1_dot_true"])
        model = LoaderModel.from_config(cfg)
        out[scenario] = (r, model, LiftMetering.from_config(cfg, model.lift))
    return out


def estimate(r, model, metering, commands=True, **kwargs):
    """The estimate over a recorded run; kwargs: ValveFlowBoomRate's (volume_a, lead_s)."""
    e = ValveFlowBoomRate(metering, model.lift.lever, K1, DT, **kwargs)
    tr, out, u1 = r.trace, [], None
    for i in range(len(r.t)):
        out.append(e.update(tr["theta1"][i], u1, tr["p1a"][i]))
        u1 = tr["u1"][i] if commands else None  # the command the spool follows until the next sample
    return np.array(out)


def rms_deg(x, truth, m):
    return math.degrees(float(np.sqrt(np.mean((x[m] - truth[m]) ** 2))))


def test_the_meter_out_orifice_gives_the_simulated_boom_speed_in_steady_lowering(runs):
    # full bucket: the load pulls, the rod side cavitates, only the drain knows the speed (3.2)
    r, model, met = runs["lower-medium"]
    tr = r.trace
    steady = (r.t > 4.0) & (r.t < 8.0)
    u1 = tr["u1"][steady]
    assert np.ptp(u1) < 1e-9 and u1[0] < -0.3  # a constant lowering command
    model_rate = np.array([met.speed(met.opening(u), p) / model.lift.lever(th)
                           for u, p, th in zip(u1, tr["p1a"][steady], tr["theta1"][steady])])
    truth = tr["theta1_dot_true"][steady]
    assert abs(model_rate.mean() / truth.mean() - 1.0) < 0.05
    # the supply-fed speed (what the pump feeds the rod side) is far slower than the boom moves
    fed = met.supply_fed_speed(met.opening(u1[0])) / model.lift.lever(float(tr["theta1"][steady].mean()))
    assert fed / truth.mean() < 0.75


def test_the_valve_model_cuts_the_observer_lag_on_full_bucket_pulses(runs):
    r, model, met = runs["lower-pulsed"]
    truth = r.trace["theta1_dot_true"]
    m = (r.t > 1.0) & (r.t < 5.0)
    hgo = HighGainObserver(K1, DT)
    plain = np.array([hgo.update(v) for v in r.trace["theta1"]])
    valve = estimate(r, model, met)
    off = estimate(r, model, dataclasses.replace(met, a_to_tank=1.3 * met.a_to_tank))  # 30 % wrong orifice
    # measured 5.6 deg/s RMS for the observer alone, 2.4 with the valve model, 2.7 with it 30 % off
    assert rms_deg(valve, truth, m) < 0.5 * rms_deg(plain, truth, m)
    assert rms_deg(off, truth, m) < 0.6 * rms_deg(plain, truth, m)


def test_the_angle_corrects_a_wrong_valve_model_in_steady_motion(runs):
    r, model, met = runs["lower-medium"]
    truth = r.trace["theta1_dot_true"]
    steady = (r.t > 4.0) & (r.t < 8.0)
    for scale in (0.7, 1.3):
        off = estimate(r, model, dataclasses.replace(met, a_to_tank=scale * met.a_to_tank))
        # the model alone is 30 % off (~3 deg/s here); the residual observer removes it
        assert abs(math.degrees(float(np.mean(off[steady] - truth[steady])))) < 0.1


def test_without_a_command_it_is_the_plain_observer(runs):
    r, model, met = runs["lower-pulsed"]
    hgo = HighGainObserver(K1, DT)
    plain = np.array([hgo.update(v) for v in r.trace["theta1"]])
    assert np.allclose(estimate(r, model, met, commands=False), plain, rtol=0, atol=1e-12)


def test_no_model_rate_into_an_end_stop(runs):
    _, model, met = runs["lower-pulsed"]
    lo = math.radians(40.0)
    e = ValveFlowBoomRate(met, model.lift.lever, K1, DT, angle_range=(lo, math.radians(130.0)))
    for _ in range(50):  # the boom rests on its lower stop with the lever held fully down
        rate = e.update(lo, -1.0, 120e5)
    assert e.model_rate == 0.0 and abs(rate) < 1e-9
    e.update(lo + math.radians(5.0), -1.0, 120e5)  # off the stop the model lowers it
    assert e.model_rate < -math.radians(5.0)


@pytest.mark.parametrize("kwargs", [{}, {"lead_s": 0.05, "accel_lead_s": 0.1}], ids=["plain", "leads"])
def test_a_nan_angle_sample_leaves_no_nan_behind(runs, kwargs):
    # one NaN boom angle while a full bucket lowers at ~6.3 deg/s, the spool open: the model's rate
    # at it (its lever NaN) stayed in the model's angle, so every later estimate was NaN and with it
    # ESL's feed-forward. Now the estimate is NaN on that tick only and back on the clean one's track
    r, model, met = runs["lower-medium"]
    kwargs = {"volume_a": model.lift.volume_a, **kwargs}
    clean = estimate(r, model, met, **kwargs)
    bad_r = dataclasses.replace(r, trace={**r.trace, "theta1": r.trace["theta1"].copy()})
    k = int(np.flatnonzero(r.t >= 5.0)[0])
    bad_r.trace["theta1"][k] = math.nan
    bad = estimate(bad_r, model, met, **kwargs)
    assert np.array_equal(bad[:k], clean[:k]) and np.isfinite(bad[k + 1:]).all()
    assert math.degrees(np.abs(clean[k - 50:k]).mean()) > 5.0  # it was lowering fast
    diff = np.degrees(np.abs(bad - clean))
    # the observer restarts at rest on the next angle, the valve model carries the rate meanwhile
    assert diff[k + 1:k + 50].max() < 0.3 and diff[k + 100:].max() < 0.01  # deg/s (0.11 and 0.002)


def test_a_lift_command_not_finite_is_not_known(runs):
    # the valve driver sends neutral for it: the spool does not follow an infinite lever to full opening
    _, model, met = runs["lower-pulsed"]
    for u1 in (math.inf, -math.inf, math.nan):
        e, unknown = (ValveFlowBoomRate(met, model.lift.lever, K1, DT) for _ in range(2))
        for _ in range(3):
            assert e.update(1.5, u1, 100e5) == unknown.update(1.5, None, 100e5)
        assert e.spool == 0.0 and e.model_rate == 0.0 and not e.driving
    e, full = (ValveFlowBoomRate(met, model.lift.lever, K1, DT) for _ in range(2))
    for _ in range(3):  # a finite lever beyond its range is the full lever: the spool opens, the boom lifts
        assert e.update(1.5, 1.7, 100e5) == full.update(1.5, 1.0, 100e5)
    assert e.spool > 0.5 and e.model_rate > 0.0 and e.driving


def chamber_a(model):
    lift = model.lift
    return lambda theta1: lift.chamber_volumes(lift.position(theta1))[0]


def burst_ratios(r, rate):
    """Per burst of lower-pulsed: the estimate over the truth around the true rate's peak
    (0.1 s before it to 0.05 s after)."""
    t, truth, out = r.t, r.trace["theta1_dot_true"], []
    for k in range(5):
        m = (t > 1.0 + k) & (t < 1.5 + k)
        i = np.flatnonzero(m)[np.argmin(truth[m])]
        w = (t >= t[i] - 0.1) & (t <= t[i] + 0.05)
        out.append(float(rate[w].mean() / truth[w].mean()))
    return np.array(out)


def test_the_oil_spring_gives_the_full_bucket_bursts_their_true_rate(runs):
    # eq. 3.5: A_a x1' = q_a - (V_a / beta) dp1a/dt. The boom's inertia drives p1a up by ~150 bar
    # within a burst; the flow alone then reads it low (measured: 0.74-0.87 of the truth at the
    # five bursts' peaks, 0.77 at the first, -19 deg/s), with the oil spring 0.94-0.98
    r, model, met = runs["lower-pulsed"]
    truth = r.trace["theta1_dot_true"]
    m = (r.t > 1.0) & (r.t < 5.5)
    flow = estimate(r, model, met)
    spring = estimate(r, model, met, volume_a=chamber_a(model))
    assert np.all(burst_ratios(r, flow) < 0.9) and burst_ratios(r, flow)[0] < 0.85
    assert np.all(np.abs(burst_ratios(r, spring) - 1.0) < 0.1)
    # over the bursts: 2.5 deg/s RMS with the flow alone, 1.7 with the oil spring
    assert rms_deg(spring, truth, m) < 0.8 * rms_deg(flow, truth, m)


def test_the_lead_is_the_lift_spools_own_path_ahead(runs):
    _, model, met = runs["lower-pulsed"]
    theta1, p1a = math.radians(100.0), 120e5
    now = ValveFlowBoomRate(met, model.lift.lever, K1, DT)
    ahead = ValveFlowBoomRate(met, model.lift.lever, K1, DT, lead_s=5 * DT)
    rates, models = [], []
    for _ in range(40):  # a step of the lever; the angle and the pressure held, so the observers agree
        rates.append(ahead.update(theta1, -1.0, p1a) - now.update(theta1, -1.0, p1a))
        models.append(now.model_rate)
    # the rate 5 ticks ahead is the model's 5 ticks later (the spool's first-order lag, exact)
    assert np.allclose(np.array(rates[:-5]), np.array(models[5:]) - np.array(models[:-5]), rtol=0, atol=1e-12)
    assert max(abs(v) for v in rates) > math.radians(2.0)  # and it does lead the opening spool


def test_a_closed_spool_leaves_the_rocking_boom_to_the_angle(runs):
    _, model, met = runs["lower-pulsed"]
    e = ValveFlowBoomRate(met, model.lift.lever, K1, DT, volume_a=chamber_a(model))
    theta1 = math.radians(100.0)
    for k in range(100):  # the boom rocks on its oil spring, +-40 bar at 2.5 Hz, the lever released
        e.update(theta1, 0.0, 120e5 + 40e5 * math.sin(2 * math.pi * 2.5 * k * DT))
        assert e.model_rate == 0.0
    assert abs(e.p1a_dot) > 1e7  # the pressure's rate is followed (Pa/s), only not fed to the tilt


def test_the_oil_spring_takes_a_rising_pressure_out_of_the_cylinders_extension(runs):
    _, model, met = runs["lower-pulsed"]
    va = chamber_a(model)(math.radians(100.0))
    # 1000 bar/s in chamber a: V_a / beta of it is oil compressed, the cylinder retracts by that
    assert met.compression_speed(1e8, va) == pytest.approx(-va * 1e8 / (1.7e9 * model.lift.area_a), rel=1e-12)
    assert met.compression_speed(1e8, va) < -0.01  # m/s: comparable to a lowering's x1' (~0.1 m/s)


def test_the_valve_drives_the_boom_only_towards_a_free_end(runs):
    # the hold's gate (felfw.control.self_levelling): the lever held down with the boom on its lower
    # stop is no motion, whatever the oil spring's noise does to the model rate (RL-60 lower-medium
    # full: the hold never took the tool there, 2.1 /s of u2 after the stop; 0.3 with this gate)
    _, model, met = runs["lower-pulsed"]
    lo, hi = math.radians(40.0), math.radians(130.0)
    e = ValveFlowBoomRate(met, model.lift.lever, K1, DT, angle_range=(lo, hi), volume_a=chamber_a(model))
    rng = np.random.default_rng(3)
    for _ in range(100):  # on the stop, p1a at tank with the transducer's 0.5 bar noise
        e.update(lo, -0.65, 2e5 + rng.normal(0.0, 0.5e5))
        assert not e.driving
    e.update(lo + math.radians(5.0), -0.65, 80e5)
    assert e.driving  # off the stop the open valve lowers it
    e.update(lo + math.radians(5.0), 0.0, 80e5)
    for _ in range(20):
        e.update(lo + math.radians(5.0), 0.0, 80e5)
    assert not e.driving  # the spool back inside its dead zone


def _rocking_lift(lead_s, rng_seed=5, rocking=True):
    """A boom lifting at 8 deg/s and rocking +-5 deg/s at 2.5 Hz on its oil spring (RL-60 full fork near
    the top, docs/esl.md: p1a swinging +-40 bar), the lever held up, the angle and the pressure with
    their transducers' noise: (true rate, estimate) per tick, rad/s."""
    cfg = sim_config("RL-60", "pallet-fork", "lift-fast", payload="full")
    model = LoaderModel.from_config(cfg)
    met = LiftMetering.from_config(cfg, model.lift)
    e = ValveFlowBoomRate(met, model.lift.lever, K1, DT, angle_range=model.boom_range, volume_a=chamber_a(model),
                          accel_lead_s=lead_s)
    rng = np.random.default_rng(rng_seed)
    w = 2 * math.pi * 2.5
    swing = math.radians(5.0) if rocking else 0.0
    truth, est = [], []
    for k in range(300):
        t = k * DT
        rate = math.radians(8.0) + swing * math.sin(w * t)
        theta1 = math.radians(95.0) + math.radians(8.0) * t - swing / w * (math.cos(w * t) - 1.0)
        p1a = 130e5 - 8e5 * math.degrees(swing) * math.sin(w * t)  # the oil spring: p1a swings against the rate (~+-40 bar)
        est.append(e.update(theta1 + rng.normal(0.0, math.radians(0.02)), 1.0, p1a + rng.normal(0.0, 0.5e5)))
        truth.append(rate)
    return np.array(truth), np.array(est)


def _phase_deg(x, f_hz=2.5):
    """Phase (deg) of x's component at f_hz, least squares over the ticks."""
    t = np.arange(x.size) * DT
    a = np.column_stack([np.sin(2 * math.pi * f_hz * t), np.cos(2 * math.pi * f_hz * t), np.ones_like(t)])
    c, *_ = np.linalg.lstsq(a, x, rcond=None)
    return math.degrees(math.atan2(c[1], c[0])), math.hypot(c[0], c[1])


def test_the_slope_lead_advances_the_rocking_estimate_by_the_tilts_lag():
    truth, plain = _rocking_lift(0.0)
    _, led = _rocking_lift(0.08)
    s = slice(100, 300)  # after the observer has converged
    phase_plain, amp_plain = _phase_deg(plain[s])
    phase_led, amp_led = _phase_deg(led[s])
    # 0.08 s at 2.5 Hz is 72 deg; along a slope low-passed over 0.03 s the first-order extrapolation
    # advances the rocking by atan(wT) less the filter's lag, ~35-50 deg (the loop oscillates without)
    assert 30.0 < phase_led - phase_plain < 60.0
    assert amp_plain > math.radians(2.0)  # the rocking is in the estimate (from the oil spring)
    assert amp_led < 2.0 * amp_plain  # the extrapolation does not blow it up
    # and the transducers' noise alone, the boom lifting steadily: the lead adds < 1 deg/s of it
    quiet_plain, quiet_led = (_rocking_lift(lead, rocking=False)[1][100:] for lead in (0.0, 0.08))
    assert math.degrees(float(np.std(quiet_led - quiet_plain))) < 1.0


def test_no_slope_lead_at_an_end_stop_nor_past_zero():
    cfg = sim_config("RL-60", "pallet-fork", "lift-fast", payload="full")
    model = LoaderModel.from_config(cfg)
    met = LiftMetering.from_config(cfg, model.lift)
    lo, hi = model.boom_range
    e = ValveFlowBoomRate(met, model.lift.lever, K1, DT, angle_range=(lo, hi), accel_lead_s=0.08)
    theta1 = hi - math.radians(10.0)
    for k in range(100):  # lifting at ~9 deg/s towards the stop
        theta1 += math.radians(9.0) * DT
        e.update(theta1, 1.0, 130e5)
    for _ in range(10):  # the boom stops dead: the slope's extrapolation would reverse the boom
        r = e.update(theta1, 1.0, 130e5)
        assert r >= 0.0
    near = ValveFlowBoomRate(met, model.lift.lever, K1, DT, angle_range=(lo, hi), accel_lead_s=0.08)
    plain = ValveFlowBoomRate(met, model.lift.lever, K1, DT, angle_range=(lo, hi))
    theta1 = hi - math.radians(0.9)  # inside the 1 deg band: the estimate is the plain one
    for k in range(30):
        th = theta1 + math.radians(0.05) * math.sin(2 * math.pi * 2.5 * k * DT)
        assert near.update(th, 1.0, 130e5) == plain.update(th, 1.0, 130e5)
