"""The payload estimator's float paths against the numpy code they replaced: the one-parameter
RLS bit for bit, the steady-motion detector's window means within n/2 ulp and the same verdict
on every tick, and the standard deviation kept between updates equal to a fresh computation."""

from __future__ import annotations

import math

import numpy as np

from felfw.estimation.online import OnlineSettings, SteadyMotionDetector
from felfw.estimation.rls import RecursiveLeastSquares, ScalarRecursiveLeastSquares


def test_scalar_rls_is_bit_identical_to_the_numpy_rls():
    """Payload-like numbers (phi ~ r/sigma, y ~ phi m, P0 = full scale^2), uninformative samples
    and the trace bound all exercised; every state after every sample equal as floats."""
    rng = np.random.default_rng(17)
    for forgetting, p0, p_max in ((0.998, 2000.0**2, 2000.0**2), (0.9, 1e4, 1.2e4), (1.0, 1.0, None)):
        ref = RecursiveLeastSquares(1, forgetting, p0=p0, p_max=p_max)
        fast = ScalarRecursiveLeastSquares(forgetting, p0=p0, p_max=p_max)
        clipped = refused = 0
        for k in range(6000):
            if k % 1500 == 0:
                ref.reset(), fast.reset()
            weak_only = k % 1500 > 1200  # little information and forgetting: P grows into its bound
            phi = float(rng.normal(0, 1e-3)) if weak_only else \
                float(rng.choice([0.0, 1e-6, rng.normal(0, 3.0), rng.normal(0, 1e-3)], p=[0.05, 0.05, 0.7, 0.2]))
            y = phi * 812.5 + float(rng.normal(0, 0.5))
            p_before = fast.p
            ok = fast.update(phi, y)
            assert ref.update([phi], y) is ok
            refused += not ok
            clipped += ok and abs(fast.p - fast.p_max) <= 1e-12 * fast.p_max < abs(p_before - fast.p_max)
            assert fast.x == float(ref.x[0]) and fast.p == float(ref.P[0, 0]) and fast.updates == ref.updates
        assert refused > 100
        assert clipped > 0 or forgetting != 0.9  # lambda = 0.9: the weak blocks run into the bound


class NumpyMeansDetector(SteadyMotionDetector):
    """The detector as it was: numpy means of the window's halves."""

    def half_means(self):
        h = self.n // 2
        arr = np.fromiter(self.buf, float, self.n)
        return float(arr[:h].mean()), float(arr[h:].mean())


def test_detector_means_within_half_window_ulps_and_the_same_verdict_every_tick():
    rng = np.random.default_rng(3)
    s = OnlineSettings()
    fast, ref = SteadyMotionDetector(0.01, s), NumpyMeansDetector(0.01, s)
    # lifts and lowerings at 1-15 deg/s with noise, starts, stops and holds; speeds near the
    # thresholds (min speed, the halves' spread) on purpose
    t = np.arange(20000) * 0.01
    speed = np.radians(np.where(np.sin(t / 3.0) > 0, 1.0, -1.0) * (1.0 + 7.0 * (1 + np.sin(t / 17.0))))
    speed *= (np.sin(t / 5.0) > -0.3) * 1.0  # holds
    speed += rng.normal(0, np.radians(0.3), t.size)
    verdicts = set()
    for v in speed:
        d = fast.update(float(v))
        assert d == ref.update(float(v))
        verdicts.add(d)
        if len(fast.buf) == fast.n:
            h = fast.n // 2
            a, b = fast.half_means()
            ra, rb = NumpyMeansDetector.half_means(fast)
            scale = max(abs(x) for x in fast.buf)
            assert abs(a - ra) <= h * math.ulp(scale) and abs(b - rb) <= h * math.ulp(scale)
    assert verdicts == {-1, 0, 1}


def test_the_std_kept_between_updates_equals_a_fresh_one(payload_calibration):
    """The estimator recomputes its std only after an update or a reset: at every tick of a
    lift, hold and lowering it must equal the formula evaluated afresh."""
    from felfw.config import load_config
    from felfw.control.differentiators import HighGainObserver
    from felfw.estimation.calibration_file import read_calibration
    from felfw.estimation.online import OnlinePayloadEstimator
    from felfw.estimation.quasi_static import QuasiStaticModel
    from felfw.estimation.regressors import PayloadRegressors
    from tests.payload.synthetic import synthetic_run

    regs = PayloadRegressors.from_config(load_config("RL-80", "bucket-200"))
    cal = read_calibration(payload_calibration).methods["friction"]
    est = OnlinePayloadEstimator(QuasiStaticModel.for_calibration(regs, cal), cal, 0.01, regs.model.boom_range[0])
    d = synthetic_run(regs.model, "x.csv", "test", 600.0, seed=5).data
    h1, h2 = HighGainObserver(20.0, 0.01), HighGainObserver(20.0, 0.01)
    for i in range(len(d["t"])):
        st = est.step(d["theta1"][i], d["theta2"][i], d["p1a"][i], d["p1b"][i], d["p2a"][i], d["p2b"][i],
                      h1.update(d["theta1"][i]), h2.update(d["theta2"][i]))
        assert st.std_kg == est._std()
    assert est.steady_updates > 100 and st.std_kg < 0.01 * regs.full_scale_kg


def test_viscosity_ratio_of_one_sample_without_oil_temperature_is_the_array_paths():
    from felfw.estimation.friction import oil_viscosity_ratio

    temps = np.array([math.nan, 25.0, 40.0, 80.0, math.inf, -math.inf])
    by_array = oil_viscosity_ratio(temps, 40.0)
    for t, want in zip(temps, by_array):
        assert oil_viscosity_ratio(float(t), 40.0) == want  # the float shortcut changes no value
    assert by_array[0] == 1.0 and by_array[3] < 0.5  # 40 degC warmer: the oil is about 3.6x thinner


def test_the_fast_path_benchmark_times_each_pair():
    from felfw.perf.fast_paths import bench_fast_paths

    r = bench_fast_paths(rounds=1)
    assert set(r) == {"can_decode", "can_encode", "rls_update", "steady_window_means"}
    for pair in r.values():
        assert pair["reference_us"] > 0 and pair["fast_us"] > 0
        assert abs(pair["ratio"] - pair["reference_us"] / pair["fast_us"]) <= 0.02 * pair["ratio"]


def _payload_states(rng, n):
    """Loader states across the working range, with the edge values a float path can round or
    sign differently: zeros of either sign, NaN and infinities among them."""
    th1 = rng.uniform(-0.6, 1.2, n)
    th2 = rng.uniform(-2.0, 0.8, n)
    rates = rng.normal(0.0, 0.3, (4, n)) * rng.choice([0.0, 1e-6, 1.0, 10.0], (4, n))
    angle_edges, rate_edges = np.array([0.0, -0.0, math.nan]), np.array([0.0, -0.0, math.nan, math.inf, -math.inf])
    for x, edges in ((th1, angle_edges), (th2, angle_edges), *((r, rate_edges) for r in rates)):  # math.cos(inf) raises
        x[rng.integers(0, n, n // 50)] = rng.choice(edges, n // 50)
    return th1, th2, rates


def _same(a, b) -> bool:
    """Equal as floats, NaN included, and zeros of the same sign."""
    a, b = float(a), float(b)
    return (a == b and math.copysign(1.0, a) == math.copysign(1.0, b)) or (math.isnan(a) and math.isnan(b))


def test_one_samples_gravity_weightings_and_dynamic_torques_are_numpys_bit_for_bit():
    """PayloadRegressors on one float sample (the online regression's path) against the array
    code it replaced: the gravity columns against their general path's, the four gravity weightings against `weights @ phi`, dynamic_torques
    against A(theta) theta'' + C theta' built from mass_matrix and coriolis_torques at 0 and
    1 kg; the array path (offline) against the same, element by element."""
    from felfw.config import load_config
    from felfw.estimation.regressors import PayloadRegressors

    regs = PayloadRegressors.from_config(load_config("RL-80", "bucket-200"))
    dyn = regs.model.dynamics
    rng = np.random.default_rng(23)
    n = 4000
    th1, th2, (v1, v2, a1, a2) = _payload_states(rng, n)
    pitch, roll = rng.normal(0, 0.1, n), rng.normal(0, 0.1, n)
    weightings = {"payload_regressor": regs._per_kg, "payload_regressor_tool": regs._per_kg_tool,
                  "tool_gravity": regs._tool, "tool_gravity_tool": regs._tool_tool}

    def reference_dynamics(theta2, w1, w2, b1, b2):
        out = []
        for m in (0.0, 1.0):
            a11, a12, a22 = dyn.mass_matrix(theta2, m)
            c1, c2 = dyn.coriolis_torques(theta2, w1, w2, m)
            out.append((a11 * b1 + a12 * b2 + c1, a12 * b1 + a22 * b2 + c2))
        (d1, d2), (e1, e2) = out
        return d1, d2, e1 - d1, e2 - d2

    phi_all = regs.gravity_columns(th1, th2, pitch, roll)
    dyn_all = regs.dynamic_torques(th2, v1, v2, a1, a2)
    for name, w in weightings.items():
        assert np.array_equal(getattr(regs, name)(phi_all), w.array @ phi_all, equal_nan=True), name
    for got, want in zip(dyn_all, reference_dynamics(th2, v1, v2, a1, a2)):
        assert np.array_equal(got, want, equal_nan=True)
    for i in range(n):
        phi = regs.gravity_columns(float(th1[i]), float(th2[i]), float(pitch[i]), float(roll[i]))
        # the Python-float path against the general one (numpy scalars take ops())
        general = regs.gravity_columns(th1[i], th2[i], pitch[i], roll[i])
        assert all(_same(a, b) for a, b in zip(phi, general)), i
        for name, w in weightings.items():
            got = getattr(regs, name)(phi)
            assert type(got) is float and _same(got, w.array @ phi), (name, i)
        state = (float(th2[i]), float(v1[i]), float(v2[i]), float(a1[i]), float(a2[i]))
        for got, want, offline in zip(regs.dynamic_torques(*state), reference_dynamics(*state), dyn_all):
            assert _same(got, want) and _same(got, offline[i]), i
    # what the sample set holds: lifts and tool moves whose inertia torque is physically there
    assert np.nanmax(np.abs(dyn_all[0][np.isfinite(dyn_all[0])])) > 1e3  # N m
