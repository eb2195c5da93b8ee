"""The online regression's one-sample float path (QuasiStaticModel.regression_one) against the
array code it replaced (regression() on a one-sample MotionSamples), bit for bit, for every
method and optional column; the float dot product against numpy's; and the estimator on the
float path against the same estimator fed through regression(), state for state."""

from __future__ import annotations

import itertools
import math

import numpy as np

from felfw.config import load_config
from felfw.estimation.online import SEQUENTIAL_DOT_BELOW, OnlinePayloadEstimator, _dot, replay
from felfw.estimation.quasi_static import CHAMBERS, TILT_FRICTION, MotionSamples, QuasiStaticModel
from felfw.estimation.friction import FRICTION_PARAMETERS
from felfw.estimation.regressors import PayloadRegressors


def _same(a, b) -> bool:
    """Equal as floats, NaN included, and zeros of the same sign."""
    a, b = float(a), float(b)
    return (a == b and math.copysign(1.0, a) == math.copysign(1.0, b)) or (math.isnan(a) and math.isnan(b))


def _samples(rng, n):
    """Loader states across the working range (rad, rad/s, rad/s^2, Pa, degC) with the values a
    float path can round or sign differently: zeros of either sign, speeds inside the tilt's
    still band, pressures at the transducers' floor, NaN temperatures."""
    th1, th2 = rng.uniform(-0.6, 1.2, n), rng.uniform(-2.0, 0.8, n)
    v = rng.normal(0.0, 0.2, (2, n)) * rng.choice([0.0, -0.0, 1e-4, 1.0], (2, n))
    a = rng.normal(0.0, 0.05, (2, n)) * rng.choice([0.0, -0.0, 1.0], (2, n))
    p = rng.uniform(-1e5, 250e5, (4, n)) * rng.choice([0.0, 1.0, 1.0, 1.0], (4, n))
    pitch, roll = rng.normal(0.0, 0.1, n), rng.normal(0.0, 0.1, n)
    temp = np.where(rng.random(n) < 0.3, math.nan, rng.uniform(-10.0, 90.0, n))
    return np.array([th1, th2, *p, *v, *a, pitch, roll, temp]).T


def test_one_sample_regression_is_the_array_paths_bit_for_bit():
    regs = PayloadRegressors.from_config(load_config("RL-80", "bucket-200"))
    rng = np.random.default_rng(29)
    rows = _samples(rng, 300)
    models = [QuasiStaticModel(regs, "paper-c")]
    for method, viscous, inertia, stribeck, ref, floor in itertools.product(
            ("friction", "moment"), (True, False), (True, False), (True, False), (None, 40.0), ((), CHAMBERS)):
        tilt = TILT_FRICTION if method == "moment" and viscous else FRICTION_PARAMETERS
        models.append(QuasiStaticModel(regs, method, viscous, inertia, ref, stribeck, tilt, floor))
    compared = 0
    for model, directions in itertools.product(models, ([1], [1, -1])):
        k = len(model.column_names(directions))
        for i, row in enumerate(rows):
            sat = dict(zip(CHAMBERS, rng.random(4) < 0.3)) if i % 3 else ({} if i % 2 else None)
            sat = None if sat is None else {c: True for c, on in sat.items() if on}
            # Python floats (the plugin's) and numpy scalars (replay() of a recorded run's arrays)
            values = row.tolist() if i % 2 else list(row)
            # None: nothing saturated (the online caller's when the transducers' range is unknown)
            want = model.regression(MotionSamples(*values, 0.01), directions, {} if sat is None else sat)
            got = model.regression_one(*values, directions, sat)
            assert type(got[1]) is list and len(got[1]) == k == want[1].shape[-1]
            assert _same(got[0], want[0]) and _same(got[2], want[2]), (model.method, i)
            assert all(_same(a, b) for a, b in zip(got[1], want[1])), (model.method, i, got[1], want[1])
            compared += 1
    assert compared == len(models) * 2 * len(rows)


def test_float_dot_is_numpys_dot_bit_for_bit():
    """The steady tick's y - X theta: numpy sums fewer than SEQUENTIAL_DOT_BELOW products left to
    right on this machine; _dot must give its bits at every length (above it by numpy itself)."""
    rng = np.random.default_rng(31)
    for n in range(0, SEQUENTIAL_DOT_BELOW + 6):
        for _ in range(3000):
            x = rng.standard_normal(n) * 10.0 ** rng.integers(-6, 7, n)
            w = rng.standard_normal(n) * 10.0 ** rng.integers(-6, 7, n)
            if n and rng.random() < 0.1:
                x[rng.integers(0, n)] = rng.choice([0.0, -0.0, math.inf, math.nan])
            assert _same(_dot(x.tolist(), w.tolist()), float(x @ w)), (n, x, w)


class ArrayPathModel:
    """A model whose regression_one goes through regression() on a one-sample MotionSamples: the
    estimator's path before the float one."""

    def __init__(self, model):
        self.model = model
        self.terms, self.method = model.terms, model.method

    def regression_one(self, *values_directions_saturated):
        *values, directions, saturated = values_directions_saturated
        y, X, r = self.model.regression(MotionSamples(*values, 0.01), directions, saturated)
        return y, X.tolist(), r


def test_estimator_on_the_float_path_is_the_array_paths_state_for_state():
    """A cavitating tilt's calibration and test lifts (tests/payload/conftest.py), the p2b
    readings at the floor saturated or clipped through the window: every estimate, std and
    verdict of the float path equal to the array path's."""
    from felfw.estimation.offline import calibrate_dataset

    from .conftest import cavitating_tilt_dataset, machine

    model, _ = machine("RL-80", "bucket-200")
    regs = PayloadRegressors(model, pressure_floor_Pa=0.0)
    ds = cavitating_tilt_dataset()
    cal = calibrate_dataset(ds, regs, only=("moment",)).methods["moment"]
    rng = np.random.default_rng(5)
    updates = 0
    for run in ds.test_runs[:3]:
        data = dict(run.blinded().data)
        data["p1b"] = np.maximum(0.3e5 + rng.normal(0.0, 0.5e5, len(data["t"])), 0.0)  # clipped, not saturated
        qs = QuasiStaticModel.for_calibration(regs, cal)
        fast = OnlinePayloadEstimator(qs, cal, 0.01, regs.model.boom_range[0])
        ref = OnlinePayloadEstimator(ArrayPathModel(qs), cal, 0.01, regs.model.boom_range[0])
        a, b = replay(fast, data), replay(ref, data)
        for x, y in ((a.estimate_kg, b.estimate_kg), (a.std_kg, b.std_kg)):
            assert np.array_equal(x, y, equal_nan=True)
        assert np.array_equal(a.valid, b.valid) and np.array_equal(a.steady, b.steady)
        assert fast.sum_rX == ref.sum_rX and fast.rls.x == ref.rls.x
        updates += fast.steady_updates
    assert updates > 300


def test_the_std_quadratic_form_by_dot_is_matmuls_bit_for_bit():
    """_std's g' cov g by ndarray.dot (the estimator's) against g @ cov @ g (what it replaced), for
    covariances of every size a calibration has, both memory layouts."""
    rng = np.random.default_rng(37)
    for n in (2, 6, 10, 13, 17):
        for layout in (np.ascontiguousarray, np.asfortranarray):
            for _ in range(500):
                a = rng.standard_normal((n, n)) * 10.0 ** rng.integers(-4, 5, (n, n))
                cov, g = layout(a @ a.T), rng.standard_normal(n) * 10.0 ** rng.integers(-4, 5, n)
                assert _same(float(g.dot(cov).dot(g)), float(g @ cov @ g)), (n, layout)


def test_gravity_columns_one_and_the_dynamics_pair_are_the_general_paths_bit_for_bit():
    """LoaderDynamics.gravity_regressor_one (a list of floats) against gravity_regressor's array
    of one sample and of all samples at once, and inertia_coriolis_torques_pair against
    inertia_coriolis_torques, for Python floats and numpy scalars, zeros of either sign and
    non-finite rates included."""
    regs = PayloadRegressors.from_config(load_config("RL-80", "bucket-200"))
    dyn = regs.model.dynamics
    rng = np.random.default_rng(41)
    n = 3000
    th1, th2, v1, v2, a1, a2, pitch, roll = (_samples(rng, n).T[i] for i in (0, 1, 6, 7, 8, 9, 10, 11))
    for x in (v1, v2, a1, a2):
        x[rng.integers(0, n, n // 50)] = rng.choice([0.0, -0.0, math.nan, math.inf, -math.inf], n // 50)
    th1[rng.integers(0, n, n // 50)] = -0.0
    every = dyn.gravity_regressor(th1, th2, pitch, roll)
    moving = 0
    for i in range(n):
        for scalar in (float, np.float64):
            angles = [scalar(x[i]) for x in (th1, th2, pitch, roll)]
            got = regs.gravity_columns_one(*angles)
            assert type(got) is list and len(got) == 5
            want = dyn.gravity_regressor(*angles)
            assert all(_same(a, b) and _same(a, c) for a, b, c in zip(got, want, every[:, i])), i
            state = [scalar(x[i]) for x in (th2, v1, v2, a1, a2)]
            # the reference: A(theta) theta'' + C(theta, theta') theta' from the general model calls
            want = []
            for kg in (0.0, 1.0):
                a11, a12, a22 = dyn.mass_matrix(state[0], kg)
                c1, c2 = dyn.coriolis_torques(state[0], state[1], state[2], kg)
                want += [a11 * state[3] + a12 * state[4] + c1, a12 * state[3] + a22 * state[4] + c2]
            d1 = want[0]
            listed = [x for d in dyn.inertia_coriolis_torques(*state, (0.0, 1.0)) for x in d]
            pair = dyn.inertia_coriolis_torques_pair(*state, 0.0, 1.0)
            assert all(_same(a, b) and _same(a, c) for a, b, c in zip(pair, want, listed)), i
        moving += abs(d1) > 1e3  # N m: inertia torques that are physically there
    assert moving > n // 100  # ~2 % of these states
