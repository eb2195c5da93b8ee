"""Clipped pressure readings: a chamber near the bottom of its transducer's range (0 bar), whose
noise (0.5 bar, loaders.json) the transducer clips, is not saturated; its readings at the floor
stand for the mean below the floor of a normal reading with the window's share there
(quasi_static.clipped_reading_Pa), offline and online alike."""

from __future__ import annotations

import numpy as np
import pytest

from felfw.estimation.quasi_static import MotionSamples, clipped_reading_Pa, saturation, unclip, window_saturation


def _clipped_chamber(mean_bar: float, n: int = 3000, seed: int = 3):
    rng = np.random.default_rng(seed)
    reading = np.maximum(mean_bar * 1e5 + rng.normal(0.0, 0.5e5, n), 0.0)
    z = np.zeros(n)
    return MotionSamples(z + 1.0, z, z + 5e6, z + 3e5, z + 2e6, reading, z, z, z, z, z, z, z, 0.01)


@pytest.mark.parametrize("mean_bar", [-0.6, -0.3, 0.0, 0.5])
def test_clipped_readings_keep_the_chambers_mean(mean_bar):
    """A p2b reading whose mean lies 0.6 bar under to 0.5 bar over the floor (16-88 % of it
    clipped): unclipped, the run's mean reading is the true one within 0.05 bar; at face value
    it is 0.2-0.63 bar high where half or more is clipped."""
    s = _clipped_chamber(mean_bar)
    assert not saturation(s, 0.0) or np.mean(saturation(s, 0.0)["p2b"]) < 0.03  # clipped, not saturated
    face = float(np.mean(s.p2b)) / 1e5
    mean = float(np.mean(unclip(s, 0.0).p2b)) / 1e5
    print(f"mean {mean_bar:+.1f} bar: clipped {np.mean(s.p2b == 0):.2f}, face value {face:+.3f}, unclipped {mean:+.3f}")
    assert abs(mean - mean_bar) <= 0.05
    if mean_bar <= 0.0:
        assert face - mean_bar >= 0.2


def test_online_reads_a_clipped_reading_as_offline_does():
    """window_saturation over the window centred on the sample weighed gives the stand-in that
    unclip gives offline at that sample, and a window at the floor throughout is saturated."""
    s = _clipped_chamber(-0.3, n=400)
    offline = unclip(s, 0.0).p2b
    readings = np.stack([s.p1a, s.p1b, s.p2a, s.p2b], axis=1)
    half = 15  # 0.15 s at 100 Hz: quasi_static.SATURATION_WINDOW_S / 2
    checked = 0
    for i in range(half, len(s.p2b) - half):
        if s.p2b[i] != 0.0:
            continue
        sat, clipped = window_saturation(readings[i:i + half + 1], 0.0, readings[i - half:i])
        assert not sat and clipped["p2b"] == pytest.approx(offline[i], abs=1.0)
        checked += 1
    assert checked > 100
    full = np.tile([5e6, 3e5, 2e6, 0.0], (2 * half + 1, 1))
    sat, clipped = window_saturation(full[half:], 0.0, full[:half])
    assert sat == {"p2b": True} and not clipped
    assert clipped_reading_Pa(0.5, 0.0) == pytest.approx(-0.5e5 * 0.7979, rel=1e-3)  # -s phi(0) / 0.5


def test_the_machines_own_transducer_noise_is_what_a_clipped_reading_stands_for():
    """A transducer twice as noisy as the reference's (1 bar, the config's noise_std_bar): its
    chamber 0.5 bar under the floor, unclipped with its own noise, keeps its mean within 0.1 bar;
    with the reference's 0.5 bar it would read ~0.4 bar high. The config's figure reaches the
    estimator (PayloadRegressors.from_config)."""
    from felfw.config import load_config
    from felfw.estimation.regressors import PayloadRegressors

    rng = np.random.default_rng(5)
    n = 3000
    reading = np.maximum(-0.5e5 + rng.normal(0.0, 1.0e5, n), 0.0)
    z = np.zeros(n)
    s = MotionSamples(z + 1.0, z, z + 5e6, z + 3e5, z + 2e6, reading, z, z, z, z, z, z, z, 0.01)
    own = float(np.mean(unclip(s, 0.0, 1.0e5).p2b)) / 1e5
    reference = float(np.mean(unclip(s, 0.0).p2b)) / 1e5
    assert abs(own + 0.5) < 0.1
    assert reference - own > 0.25
    cfg = load_config(loader="RL-80", implement="bucket-200")
    assert PayloadRegressors.from_config(cfg).pressure_noise_Pa == pytest.approx(
        cfg.sensors.cylinder_pressures.noise_std_bar * 1e5)
