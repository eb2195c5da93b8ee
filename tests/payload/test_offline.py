"""Offline estimators on synthetic quasi-static data (the algebra; the acceptance figures on
the simulator's data are in test_acceptance_sim.py)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from felfw.dataset import Dataset
from felfw.estimation.offline import calibrate_dataset, error_fs_pct, estimate_run

from .conftest import cavitating_tilt_dataset, machine
from .synthetic import synthetic_run


def _errors(regs, ds, cal, method, runs=None):
    out = []
    for run in runs if runs is not None else ds.test_runs:
        est = estimate_run(run, regs, cal, method)
        assert est.estimate_kg is not None, (method, run.file, est.problem)
        out.append(error_fs_pct(est.estimate_kg, run.payload_kg, regs.full_scale_kg))
    return np.array(out)


@pytest.mark.parametrize("fixture", ["rl80_bucket", "rl60_fork"])
def test_friction_model_within_one_percent_fs_and_beats_paper_c(fixture, request):
    _, regs, ds, cal = request.getfixturevalue(fixture)
    friction = _errors(regs, ds, cal, "friction")
    paper_c = _errors(regs, ds, cal, "paper-c")
    assert friction.max() <= 1.0, friction
    # the data carry payload-dependent friction that Paper C cannot represent
    assert paper_c.max() > 3 * friction.max(), (paper_c, friction)


def test_test_payloads_are_never_used(rl80_bucket):
    """Changing every test run's manifest payload and truth column changes no estimate."""
    _, regs, ds, _ = rl80_bucket
    lied = []
    for r in ds.runs:
        if r.role == "test":
            data = dict(r.data, payload_kg=np.full(len(r), 5.0))
            r = replace(r, payload_kg=5.0, data=data)
        lied.append(r)
    ds2 = Dataset(Path("."), ds.loader, ds.implement, lied)
    cal1, cal2 = calibrate_dataset(ds, regs), calibrate_dataset(ds2, regs)
    for a, b in zip(ds.test_runs, ds2.test_runs):
        e1 = estimate_run(a, regs, cal1, "friction").estimate_kg
        e2 = estimate_run(b, regs, cal2, "friction").estimate_kg
        assert e1 == e2


def test_lowering_needs_lowering_calibration_and_then_is_accurate(rl80_bucket):
    model, regs, ds, cal = rl80_bucket
    lows = [synthetic_run(model, f"low-{i}.csv", "test", m, speed_deg_s=v, lower=True, seed=400 + i)
            for i, (m, v) in enumerate([(200.0, 14.0), (950.0, 10.0), (600.0, 16.0)])]
    errs = _errors(regs, ds, cal, "friction", lows)
    assert errs.max() <= 1.0, errs
    lift_only = Dataset(Path("."), ds.loader, ds.implement, [r for r in ds.runs if not r.file.startswith("cal-0") or r.file < "cal-06"])
    cal_lift = calibrate_dataset(lift_only, regs)
    assert -1 not in cal_lift.methods["friction"].directions
    est = estimate_run(lows[0], regs, cal_lift, "friction")
    assert est.estimate_kg is None and "lowering" in est.problem


def test_slope_is_corrected_by_the_imu_pitch(rl80_bucket):
    model, regs, ds, cal = rl80_bucket
    runs = [synthetic_run(model, f"slope-{i}.csv", "test", m, pitch_deg=p, seed=500 + i)
            for i, (m, p) in enumerate([(500.0, 6.0), (900.0, -6.0), (300.0, 4.0)])]
    with_pitch = _errors(regs, ds, cal, "friction", runs)
    flat = [replace(r, data={k: v for k, v in r.data.items() if k != "pitch"}) for r in runs]
    without = _errors(regs, ds, cal, "friction", flat)
    assert with_pitch.max() <= 1.0, with_pitch
    # over a lift through the horizontal the slope error is second order in most of the
    # stroke, yet 6 deg unaccounted still breaks the 1 % FS goal
    assert without.max() > 1.0 and without.max() > 3 * with_pitch.max(), (without, with_pitch)


def test_tool_moment_method_is_insensitive_to_where_the_load_sits(rl80_bucket):
    """A load 0.2 m off the configured payload COG: G1 alone is biased, G1 - G2 is not."""
    model, regs, ds, cal = rl80_bucket
    runs = [synthetic_run(model, f"cog-{i}.csv", "test", 800.0, gamma_deg=5.0, payload_cog_shift_m=sh, seed=600 + i)
            for i, sh in enumerate([(0.2, 0.0), (-0.2, 0.1)])]
    friction = _errors(regs, ds, cal, "friction", runs)
    moment = _errors(regs, ds, cal, "moment", runs)
    assert friction.min() > 2.0, friction
    assert moment.max() <= 1.5, moment
    print("cog-shift errors % FS friction", friction.round(2), "moment", moment.round(2))


def test_interpolation_baseline_is_exact_at_its_calibration_conditions_only(rl80_bucket):
    model, regs, ds, cal = rl80_bucket
    fs = regs.full_scale_kg
    same = [synthetic_run(model, "same.csv", "test", 0.5 * fs, speed_deg_s=8.0, gamma_deg=0.0, seed=700)]
    other = [synthetic_run(model, "other.csv", "test", 0.5 * fs, speed_deg_s=3.0, gamma_deg=20.0, seed=701)]
    assert _errors(regs, ds, cal, "interpolation", same).max() <= 1.0
    assert _errors(regs, ds, cal, "interpolation", other).max() > 1.0


def test_standard_deviation_covers_the_error(rl80_bucket):
    """The reported std is honest: errors beyond 4 std would mean it is made up."""
    _, regs, ds, cal = rl80_bucket
    for run in ds.test_runs:
        est = estimate_run(run, regs, cal, "friction")
        assert est.std_kg > 0
        assert abs(est.estimate_kg - run.payload_kg) <= 4 * est.std_kg + 0.002 * regs.full_scale_kg, (run.file, est)


def test_calibration_measures_its_residuals_correlation_and_run_to_run_error():
    """What the online std is built from (felfw.estimation.quasi_static.calibrate): white
    residuals count one sample each, residuals held over blocks of 8 samples about 8 (Bartlett
    weights over the 30-sample Newey-West window take a little off), and the runs' mean residuals
    beyond their noise are the model's run-to-run error."""
    from felfw.estimation.quasi_static import correlation_samples, run_bias_rms

    rng = np.random.default_rng(3)
    white = [rng.normal(0.0, 400.0, 2000) for _ in range(6)]
    assert 0.9 <= correlation_samples(white, 30) <= 1.15
    blocks = [np.repeat(rng.normal(0.0, 400.0, 250), 8) for _ in range(6)]
    assert 6.0 <= correlation_samples(blocks, 30) <= 8.5
    assert run_bias_rms(white, 1.0) < 10.0  # noise alone: the runs' means are 400 / sqrt(2000) ~ 9 N m, explained
    biased = [e + b for e, b in zip(white, (60.0, -60.0, 60.0, -60.0, 60.0, -60.0))]
    assert 50.0 <= run_bias_rms(biased, 1.0) <= 70.0


def test_calibration_keeps_the_residual_rms_of_each_direction(rl80_bucket):
    """The online noise prior of a lift is the lifts' residual RMS, not one pooled with the lowerings'."""
    _, _, _, cal = rl80_bucket
    c = cal.methods["moment"]
    assert set(c.rms_residual_by_direction_Nm) == {1, -1} == set(c.correlation_samples_by_direction)
    rms = c.rms_residual_by_direction_Nm
    pooled_sq = c.rms_residual_Nm ** 2
    assert min(rms.values()) ** 2 <= pooled_sq + 1e-6 and pooled_sq <= max(rms.values()) ** 2 + 1e-6
    again = type(c).from_dict(c.as_dict(), "test")
    assert again.rms_residual_by_direction_Nm == rms and again.run_bias_rms_by_direction_Nm == c.run_bias_rms_by_direction_Nm


def test_a_saturated_tilt_pressure_is_read_as_cavitation():
    """Loaded lifts with ESL starve the tilt's supply side, which cavitates (~-1 bar gauge); its
    transducer, -2 bar off, saturates at the bottom of its 0-400 bar range and reads 0. Taken at
    face value, with the offset that the unsaturated samples carry, the tilt torque is ~3 bar x
    A2b x lever off, about 1 % FS of payload; read as cavitation, with the offset's own column,
    the calibration (the dealer's plan) weighs it within 0.5 % FS (0.30 % FS with the pressures
    unsaturated), and the std carries the pressure a saturated reading cannot tell (-1..+1 bar here)."""
    from felfw.estimation.regressors import PayloadRegressors

    model, _ = machine("RL-80", "bucket-200")
    ds = cavitating_tilt_dataset()
    assert min(np.mean(r["p2b"] <= 0.0) for r in ds.test_runs) > 0.9  # the case under test: saturated readings
    knows_floor = PayloadRegressors(model, pressure_floor_Pa=0.0)
    blind = PayloadRegressors(model)  # the transducers' range unknown: the saturated readings at face value
    cal = calibrate_dataset(ds, knows_floor, only=("moment",))
    assert "p2b_offset_Pa" in cal.methods["moment"].names
    fixed = _errors(knows_floor, ds, cal, "moment")
    before = _errors(blind, ds, calibrate_dataset(ds, blind, only=("moment",)), "moment")
    print("saturated p2b: error % FS, read as cavitation", fixed.round(3), "at face value", before.round(3))
    assert fixed.max() <= 0.5, fixed
    assert before.max() > 3.0 * fixed.max(), (before, fixed)
    # the band -1..+0.7 bar (offset -1.7 fitted) through dm/dp2b: 8-10 kg of std (errors 1-3 kg),
    # where the sampling and calibration parts alone give 0.6-1.0 kg
    stds = np.array([estimate_run(r, knows_floor, cal, "moment").std_kg for r in ds.test_runs])
    assert 3.0 < stds.min() and stds.max() < 15.0, stds
