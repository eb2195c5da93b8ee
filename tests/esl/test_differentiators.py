"""Differentiators of thesis 6.2 on signals with a known derivative."""

import math

import numpy as np
import pytest

from felfw.control.differentiators import HighGainObserver, SuperTwistingDifferentiator

DT = 0.01  # s, the 100 Hz sensor rate
NOISE = math.radians(0.03)  # rad, angle sensor noise std (loaders.json)


def run(diff, y):
    return np.array([diff.update(v) for v in y])


def test_hgo_tracks_a_constant_boom_rate_exactly():
    # a boom lowering at 0.2 rad/s: the observer is type 2, so the rate estimate converges to it
    t = np.arange(0, 5, DT)
    d = run(HighGainObserver(9.0, DT), -0.2 * t)
    # the held (staircase) samples leave a relative bias of (k1 dt)^2 / 48 = 1.7e-4
    assert abs(d[t > 4].mean() + 0.2) < 0.2 * 2e-4  # rad/s
    assert np.ptp(d[t > 4]) < 1e-6


@pytest.mark.parametrize("k1", [9.0, 40.0])
def test_hgo_keeps_the_continuous_design_after_discretisation(k1):
    # frequency response of the derivative estimate against k2 s / (s^2 + k1 s + k2), k2 = k1^2/4
    w = 3.0  # rad/s
    t = np.arange(0, 30, DT)
    d = run(HighGainObserver(k1, DT), np.sin(w * t))
    k2 = k1 * k1 / 4
    h = k2 * 1j * w / (-(w * w) + k1 * 1j * w + k2)
    tail = t > 10
    # least-squares fit of a sin + b cos to the estimate
    basis = np.column_stack([np.sin(w * t[tail]), np.cos(w * t[tail])])
    a, b = np.linalg.lstsq(basis, d[tail], rcond=None)[0]
    gain, phase = math.hypot(a, b), math.atan2(b, a)
    assert gain == pytest.approx(abs(h), rel=0.02)
    # the zero-order hold adds at most half a sample of lag
    assert phase == pytest.approx(np.angle(h), abs=w * DT / 2 + 0.01)


def test_hgo_noise_gain_matches_theory():
    # white noise of std s at rate 1/dt through a^2 s/(s+a)^2 (a = k1/2): std = s sqrt(dt a^3 / 4)
    k1 = 9.0
    a = k1 / 2
    rng = np.random.default_rng(3)
    y = NOISE * rng.standard_normal(60_000)
    d = run(HighGainObserver(k1, DT), y)[1000:]
    assert d.std() == pytest.approx(NOISE * math.sqrt(DT * a**3 / 4), rel=0.1)


def test_std_exact_on_a_ramp_and_quiet_at_rest():
    t = np.arange(0, 4, DT)
    d = run(SuperTwistingDifferentiator(1.0, DT), 0.1 + 0.3 * t)
    assert np.abs(d[t > 2] - 0.3).max() < 1e-9
    # the implicit step lands on the sliding set: a standing signal gives exactly zero rate,
    # where the explicit step would chatter at ~L dt
    d = run(SuperTwistingDifferentiator(10.0, DT), np.full(300, 1.2))
    assert np.abs(d[100:]).max() < 1e-12


def test_std_accuracy_on_a_smooth_signal():
    # |d2y/dt2| = 0.3 * 1.5^2 = 0.675 < L = 1: accuracy of the discrete ST is O(L dt)
    t = np.arange(0, 10, DT)
    d = run(SuperTwistingDifferentiator(1.0, DT), 0.3 * np.sin(1.5 * t))
    err = d[t > 3] - 0.45 * np.cos(1.5 * t[t > 3])
    assert np.abs(err).max() < 1.0 * DT  # rad/s


def test_std_converges_in_finite_time_from_a_wrong_start():
    diff = SuperTwistingDifferentiator(2.0, DT)
    diff.reset(0.5, 0.0)  # 0.5 rad off, rate unknown
    t = np.arange(0, 6, DT)
    d = run(diff, -0.2 * t)
    settled = t[np.abs(d + 0.2) > 1e-6]
    assert settled.max() < 4.0  # s


def test_bad_tuning_is_a_clear_error():
    with pytest.raises(ValueError, match="k1"):
        HighGainObserver(0.0, DT)
    with pytest.raises(ValueError, match="L ="):
        SuperTwistingDifferentiator(-1.0, DT)
