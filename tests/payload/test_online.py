"""Online RLS estimator, its windup guards and the weighing features (synthetic data)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from felfw.estimation.online import OnlinePayloadEstimator, replay
from felfw.estimation.quasi_static import QuasiStaticModel
from felfw.estimation.rls import RecursiveLeastSquares
from felfw.estimation.weighing import Weigher

from .synthetic import synthetic_run


def test_rls_recovers_a_linear_model_and_forgets_a_change():
    rng = np.random.default_rng(1)
    rls = RecursiveLeastSquares(2, forgetting=0.99, p0=1e4)
    x_true = np.array([3.0, -2.0])
    for k in range(2000):
        if k == 1000:
            x_true = np.array([1.0, 0.5])
        phi = rng.normal(size=2)
        rls.update(phi, phi @ x_true + rng.normal(0, 0.01))
    assert np.allclose(rls.x, x_true, atol=0.01)


def test_rls_covariance_is_bounded_without_excitation():
    """Forgetting with an uninformative regressor: P would grow as lambda^-k without the bound."""
    rls = RecursiveLeastSquares(2, forgetting=0.99, p0=10.0, p_max=20.0)
    for _ in range(5000):
        rls.update([1.0, 0.0], 1.0)  # excites only the first direction
    assert np.trace(rls.P) <= 20.0 + 1e-9
    assert rls.update([0.0, 0.0], 5.0) is False  # no information: refused


def _online(regs, model, cal, **kw):
    return OnlinePayloadEstimator(QuasiStaticModel.for_calibration(regs, cal.methods["friction"]), cal.methods["friction"], 0.01, model.boom_range[0], **kw)


@pytest.mark.parametrize("payload,speed,gamma", [(300.0, 3.0, -15.0), (700.0, 15.0, 20.0), (1000.0, 6.0, 5.0)])
def test_online_within_one_percent_after_two_seconds_of_steady_lifting(rl80_bucket, payload, speed, gamma):
    model, regs, _, cal = rl80_bucket
    run = synthetic_run(model, "x.csv", "test", payload, speed_deg_s=speed, gamma_deg=gamma, seed=42)
    tr = replay(_online(regs, model, cal), run.data)
    after = tr.steady_time_s >= 2.0
    assert after.any(), "the run never had 2 s of steady lifting"
    err = np.max(np.abs(tr.estimate_kg[after] - payload)) / regs.full_scale_kg * 100
    assert err <= 1.0, err
    assert tr.valid[-1]


def test_covariance_frozen_during_a_long_hold(rl80_bucket):
    model, regs, _, cal = rl80_bucket
    run = synthetic_run(model, "x.csv", "test", 600.0, seed=3)
    est = _online(regs, model, cal)
    replay(est, run.data)
    p_before, x_before, n_before = est.rls.p, est.rls.x, est.rls.updates
    d = run.data
    i = len(d["t"]) - 1  # hold at the top for 120 s with sensor noise
    rng = np.random.default_rng(0)
    for _ in range(12000):
        st = est.step(d["theta1"][i] + rng.normal(0, 5e-4), d["theta2"][i] + rng.normal(0, 5e-4),
                      d["p1a"][i] + rng.normal(0, 5e4), d["p1b"][i], d["p2a"][i], d["p2b"][i], rng.normal(0, 0.005), 0.0)
    assert est.rls.updates == n_before
    assert est.rls.p == p_before and est.rls.x == x_before
    assert st.valid and abs(st.estimate_kg - 600.0) <= 0.01 * regs.full_scale_kg


def test_new_fill_and_dump_reset_the_estimate(rl80_bucket):
    model, regs, _, cal = rl80_bucket
    est = _online(regs, model, cal)
    run = synthetic_run(model, "x.csv", "test", 900.0, seed=4)
    assert replay(est, run.data).valid[-1]
    resets = est.resets
    d = run.data
    i = len(d["t"]) - 1
    # tip the load out: the world tool angle drops by 40 deg
    st = est.step(d["theta1"][i], d["theta2"][i] - math.radians(40), d["p1a"][i], d["p1b"][i], d["p2a"][i], d["p2b"][i], 0.0, -0.5)
    assert st.resets == resets + 1 and not st.valid and math.isnan(st.estimate_kg)
    # lowering into the fill zone resets once more, a new lift weighs the new load
    st = est.step(model.boom_range[0] + 0.01, d["theta2"][0], d["p1a"][0], d["p1b"][0], d["p2a"][0], d["p2b"][0], 0.0, 0.0)
    assert st.resets == resets + 2
    tr = replay(est, synthetic_run(model, "y.csv", "test", 200.0, seed=5).data)
    assert tr.valid[-1] and abs(tr.estimate_kg[-1] - 200.0) <= 0.01 * regs.full_scale_kg


def test_weigher_tare_accumulate_target():
    w = Weigher(target_kg=2000.0)
    assert not w.tare(35.0, 2.0, valid=False)  # an untrusted estimate never zeroes the scale
    assert w.tare(35.0, 2.0, valid=True)
    assert w.net(835.0) == pytest.approx(800.0)
    assert w.store(835.0, 3.0, True) and w.store(735.0, 3.0, True)
    assert not w.store(1000.0, 3.0, False)
    assert w.count == 2 and w.total_kg == pytest.approx(1500.0)
    assert w.remaining_kg == pytest.approx(500.0)
    # two loads share one tare error: 2 x 2 kg linearly, their own 3 kg errors in quadrature
    assert w.total_std_kg == pytest.approx(math.sqrt(2 * 3.0**2 + (2 * 2.0) ** 2))
    assert w.undo_last() and w.count == 1
    w.clear()
    assert w.total_kg == 0.0 and w.remaining_kg == 2000.0


def _config_relief_Pa():
    from felfw.config import load_config
    from felfw.estimation.regressors import PayloadRegressors

    relief = PayloadRegressors.from_config(load_config("RL-80", "bucket-200")).relief_pressure_Pa
    assert relief == pytest.approx(190e5)  # deploy/base.yaml hydraulics.relief_pressure_bar
    return relief


def _relief_stretch(run, relief_Pa, t0=4.0, t1=5.5):
    """The run with p1a at the relief setting from t0 to t1 s of a steady lift: the relief valve
    sets the force there, not the load (the torque reads ~2x a 300 kg lift's)."""
    d = dict(run.data)
    at = (d["t"] >= t0) & (d["t"] < t1)
    d["p1a"] = np.where(at, relief_Pa, d["p1a"])
    return d, at


def test_samples_at_relief_do_not_enter_the_online_estimate(rl80_bucket):
    model, regs, _, cal = rl80_bucket
    relief = _config_relief_Pa()
    run = synthetic_run(model, "x.csv", "test", 300.0, speed_deg_s=3.0, seed=7)
    d, at = _relief_stretch(run, relief)
    fs = regs.full_scale_kg
    kept = replay(_online(regs, model, cal, relief_Pa=relief), d)
    taken = replay(_online(regs, model, cal), d)  # without the relief setting: weighed as a load
    # no update during the relief stretch (nor settle_s after it): the estimate does not move there
    inside = at & np.roll(at, -1)
    assert np.all(np.diff(kept.estimate_kg)[inside[:-1]] == 0.0)
    assert abs(kept.estimate_kg[-1] - 300.0) / fs * 100 <= 0.5
    assert abs(taken.estimate_kg[-1] - 300.0) / fs * 100 >= 1.5  # what the exclusion prevents


def test_constant_velocity_regions_leave_out_samples_at_relief(rl80_bucket):
    from felfw.estimation.motion import RegionCriteria, constant_velocity_regions

    model, regs, _, _ = rl80_bucket
    run = synthetic_run(model, "x.csv", "test", 300.0, speed_deg_s=3.0, seed=7)
    relief = _config_relief_Pa()
    d, at = _relief_stretch(run, relief)
    crit = RegionCriteria()
    whole, _ = constant_velocity_regions(d["t"], d["theta1"], crit)
    split, _ = constant_velocity_regions(d["t"], d["theta1"], crit, d["p1a"], d["p1b"], relief)
    used = np.zeros(len(at), bool)
    for r in split:
        used[r.slice] = True
    assert any(at[r.slice].any() for r in whole)  # the stretch is inside a steady region without the relief test
    # ... and with it, no sample within trim_s of the stretch is used
    near = np.convolve(at, np.ones(2 * int(crit.trim_s / 0.01) - 1), "same") > 0
    assert not (used & near).any()
    assert len(split) == len(whole) + 1


def test_online_weighs_an_accelerating_lift_with_its_inertia(rl80_bucket):
    """A lift that speeds up steadily (as a fast lift does through its stroke, the lift's lever
    arm shrinking): the pressures carry eq. 3.15's inertia torque, which the online estimator
    takes from the central difference of its speed window."""
    from felfw.estimation.quasi_static import MotionSamples

    model, regs, _, cal = rl80_bucket
    c = cal.methods["friction"]
    qs = QuasiStaticModel.for_calibration(regs, c)
    payload, fs, dt, accel = 900.0, regs.full_scale_kg, 0.01, 0.03  # rad/s^2, under the detector's 0.05
    t = np.arange(0.0, 6.0, dt)
    v1 = math.radians(3.0) + accel * t
    th1 = math.radians(50.0) + math.radians(3.0) * t + 0.5 * accel * t * t
    th2 = math.pi / 2 - th1  # self-levelling: gamma 0
    z, nan = np.zeros(len(t)), np.full(len(t), math.nan)
    pb = np.full(len(t), 3.0e5)

    def torque_y(p1a):
        s = MotionSamples(th1, th2, p1a, pb, z + 5e6, pb, v1, -v1, z + accel, z - accel, z, z, nan, dt)
        return qs.regression(s, c.directions)

    p1a = z + 1e7
    for _ in range(20):  # the pressure that balances the model, inertia included (its friction depends on p1a)
        y, X, r = torque_y(p1a)
        k = (torque_y(p1a + 1e5)[0] - y) / 1e5
        p1a = p1a + (X @ c.theta + payload * r - y) / k
    data = {"t": t, "theta1": th1, "theta2": th2, "p1a": p1a, "p1b": pb, "p2a": z + 5e6, "p2b": pb}
    tr = replay(_online(regs, model, cal), data)
    # what the inertia is worth here: what leaving the accelerations out would add, % FS
    d1, _, d1_kg, _ = regs.dynamic_torques(th2, v1, -v1, z + accel, z - accel)
    c1, _, c1_kg, _ = regs.dynamic_torques(th2, v1, -v1, z, z)  # the Coriolis part, there either way
    inertia_fs = float(np.mean((d1 + payload * d1_kg - c1 - payload * c1_kg) / r)) / fs * 100
    assert inertia_fs >= 0.5, inertia_fs
    assert tr.valid[-1]
    # without the accelerations online: 1.08 % FS off (measured when this test was written)
    assert abs(tr.estimate_kg[-1] - payload) / fs * 100 <= min(0.3, 0.3 * inertia_fs)


def test_online_reads_a_saturated_tilt_pressure_as_offline_does():
    """The cavitating tilt of tests/payload/conftest.cavitating_tilt_dataset (p2b saturated at
    0 bar in every loaded test lift): online, each test lift's last estimate is the offline one
    within 0.3 % FS and within 0.6 % FS of the truth, and its std holds the saturated band
    (>= 3 kg; 0.6-1.0 kg without it, test_offline)."""
    from felfw.estimation.offline import calibrate_dataset, estimate_run
    from felfw.estimation.regressors import PayloadRegressors

    from .conftest import cavitating_tilt_dataset, machine

    model, _ = machine("RL-80", "bucket-200")
    regs = PayloadRegressors(model, pressure_floor_Pa=0.0)
    ds = cavitating_tilt_dataset()
    calset = calibrate_dataset(ds, regs, only=("moment",))
    cal = calset.methods["moment"]
    fs = regs.full_scale_kg
    for run in ds.test_runs:
        est = OnlinePayloadEstimator(QuasiStaticModel.for_calibration(regs, cal), cal, 0.01, regs.model.boom_range[0])
        tr = replay(est, run.blinded().data)
        steady = np.flatnonzero(np.isfinite(tr.estimate_kg))
        last, std = tr.estimate_kg[steady[-1]], tr.std_kg[steady[-1]]
        offline = estimate_run(run, regs, calset, "moment").estimate_kg
        print(f"{run.file}: online {last:.1f} +- {std:.1f} kg, offline {offline:.1f}, truth {run.payload_kg:.0f}")
        assert abs(last - offline) <= 0.003 * fs, (run.file, last, offline)
        assert abs(last - run.payload_kg) <= 0.006 * fs, (run.file, last)
        assert std >= 3.0, (run.file, std)


def test_online_std_carries_the_pressure_behind_a_saturated_reading():
    """A saturated reading says only that the chamber is below the transducer's floor less its
    offset: the calibration of tests/payload/conftest.cavitating_tilt_dataset fits the p2b
    offset column on a cavitating chamber (-0.97 bar), and test lifts whose p2b holds 0 bar
    instead (a transducer 2 bar low saturates there too, 100 % of the samples at the floor)
    read 6-14 kg low (RL-80 fleet machine 2's SIL slow lift, docs/payload.md: 8 kg at 0.6 bar
    behind the floor). The online std holds it: the band (quasi_static.saturation_band_std_Pa)
    is most of it, the error within 2 std, and none of these lifts is trusted (std > 0.5 % FS);
    without the band the std is 2.0-2.3 kg and the errors 3-7 times it."""
    from felfw.estimation.offline import calibrate_dataset
    from felfw.estimation.regressors import PayloadRegressors

    from .conftest import TEST_PLAN, cavitating_tilt_dataset, machine
    from .synthetic import synthetic_run

    model, _ = machine("RL-80", "bucket-200")
    regs = PayloadRegressors(model, pressure_floor_Pa=0.0)
    cal = calibrate_dataset(cavitating_tilt_dataset(), regs, only=("moment",)).methods["moment"]
    fs = regs.full_scale_kg
    errors = []
    for i, (f, v, g) in enumerate(TEST_PLAN[:3]):
        run = synthetic_run(model, f"behind-{i}.csv", "test", round(f * fs), speed_deg_s=v, gamma_deg=g, seed=900 + i,
                            offsets_bar=(1.0, -0.5, 1.0, -2.0), tilt_b_bar=0.0, pressure_floor_bar=0.0)
        assert np.mean(run.data["p2b"] <= 0.0) > 0.99  # saturated throughout, not cavitating
        est = OnlinePayloadEstimator(QuasiStaticModel.for_calibration(regs, cal), cal, 0.01, regs.model.boom_range[0])
        tr = replay(est, run.blinded().data)
        g_cal = -np.asarray(est.sum_rX) / est.sum_rr
        band = math.sqrt(float(np.sum((g_cal * est.band_std) ** 2)))
        err, std = tr.estimate_kg[-1] - run.payload_kg, tr.std_kg[-1]
        print(f"{run.file}: error {err:.1f} kg, std {std:.2f} (band {band:.2f})")
        assert abs(err) <= 2.0 * std, (run.file, err, std)
        assert band >= 0.9 * std, (run.file, band, std)
        assert not tr.valid[-1]
        errors.append(abs(err))
    assert max(errors) > 0.005 * fs  # the case under test: the saturated band matters (> 0.5 % FS)


def test_an_identified_model_reads_a_clipped_chamber_online_as_the_declared_one_does():
    """A p2b 0.3 bar above the floor behind 0.5 bar of noise (~27 % of its readings clipped at
    0, not saturated): online, the firmware's calibration loaded as an identified model with
    nothing added (IdentifiedModel.from_calibration) weighs every sample as the declared model
    does, to 1e-9 kg. Before, it tested saturation on the one sample it weighed, so each clipped
    reading counted as cavitation plus the calibrated offset (RL-80 fleet machine 2's SIL:
    0.745 % FS deployed against the firmware's 0.292 with a term fitted to make up for it)."""
    from felfw.estimation.identified import IdentifiedModel
    from felfw.estimation.offline import calibrate_dataset
    from felfw.estimation.regressors import PayloadRegressors

    from .conftest import cavitating_tilt_dataset, machine

    model, _ = machine("RL-80", "bucket-200")
    regs = PayloadRegressors(model, pressure_floor_Pa=0.0)
    ds = cavitating_tilt_dataset()
    cal = calibrate_dataset(ds, regs, only=("moment",)).methods["moment"]
    run = ds.test_runs[-1]
    data = dict(run.blinded().data)
    rng = np.random.default_rng(11)
    data["p2b"] = np.maximum(0.3e5 + rng.normal(0.0, 0.5e5, len(data["t"])), 0.0)
    clipped = float(np.mean(data["p2b"] == 0.0))
    assert 0.15 < clipped < 0.4  # the case under test: clipped, far from the 97 % of saturation
    declared = replay(OnlinePayloadEstimator(QuasiStaticModel.for_calibration(regs, cal), cal, 0.01,
                                             regs.model.boom_range[0]), data)
    ident = IdentifiedModel.from_calibration(regs, "RL-80", "bucket-200", cal)
    identified = replay(OnlinePayloadEstimator(ident, cal, 0.01, regs.model.boom_range[0]), data)
    both = np.isfinite(declared.estimate_kg)
    assert both.sum() > 100
    assert np.array_equal(both, np.isfinite(identified.estimate_kg))
    assert np.max(np.abs(declared.estimate_kg[both] - identified.estimate_kg[both])) < 1e-9
