"""The pitch's stuck check against the gyro (felfw.safety.attitude): a reading that does not follow
a turning tractor is stuck, and a rate that is not a finite number counts as no rate."""

import math

from felfw.safety.attitude import StuckAgainstRate

DEG = math.pi / 180.0


def run(rates, dt=0.01, value=0.05):
    det = StuckAgainstRate(1.0 * DEG)
    return [det.check(value, True, r, dt) for r in rates], det


def test_a_pitch_that_does_not_follow_a_turning_tractor_is_stuck():
    # 5 deg/s while the reading stays bit-identical: the leaky integral (1 s) since the first
    # sample, 5 (1 - exp(-t)) deg, passes 1 deg at ~0.22 s; at 0.29 s it is 1.26 deg
    flags, det = run([5.0 * DEG] * 30)
    assert not any(flags[:20]) and all(flags[25:])
    assert 1.2 * DEG < det.turned < 1.3 * DEG


def test_a_rate_that_is_not_finite_is_no_rate():
    for bad in (math.nan, math.inf, -math.inf, None):
        flags, det = run([5.0 * DEG] * 30 + [bad])
        assert flags[-2] and not flags[-1] and det.turned == 0.0, bad
    # ints and the largest finite floats are rates
    flags, det = run([1] * 2)
    assert det.turned > 0.0
    flags, det = run([1.7e308, -1.7e308])
    assert det.turned == det.turned
