"""Exact (zero-order-hold) discretisation of the small linear observers used by ESL.

The firmware samples every sensor at a fixed rate and holds the value until the next sample,
so a zero-order hold on the measurement is the true input of a discrete observer. The ZOH
map keeps the continuous design's poles exactly (z = exp(s dt)) at any gain and any rate,
where forward Euler moves them (z = 1 + s dt) and goes unstable for s dt < -2: with a single
tuning parameter (the bandwidth) the parameter then means the same thing at 100 Hz and 1 kHz.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm


# The maps computed so far, by (a, b, dt) exactly: ESL's engage tick retunes its observers to the
# tuning row it picks, and scipy's expm costs 0.1-20 ms there (its first calls, a loaded host: a tick
# overrun at 100 Hz); plugins/esl.py discretises every row at configure, the tick finds them here.
_MAPS: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
_MAPS_KEPT = 256


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) with x[k+1] = Ad x[k] + Bd u[k] for dx/dt = a x + b u, u held over dt (s)."""
    a = np.atleast_2d(np.asarray(a, dtype=float))
    b = np.asarray(b, dtype=float).reshape(a.shape[0], -1)
    if not dt > 0:
        raise ValueError(f"sample period dt = {dt!r} s: expected > 0")
    key = (a.shape, a.tobytes(), b.shape, b.tobytes(), float(dt))
    maps = _MAPS.get(key)
    if maps is None:
        n, m = b.shape
        block = np.zeros((n + m, n + m))
        block[:n, :n] = a
        block[:n, n:] = b
        e = expm(block * dt)
        if len(_MAPS) >= _MAPS_KEPT:
            _MAPS.clear()
        maps = _MAPS[key] = (e[:n, :n].copy(), e[:n, n:].copy())
    return maps[0].copy(), maps[1].copy()  # copies: a caller's change never reaches the next one
