"""The machine config's calibration section as the sensor drivers apply it (can.sensors on the
cab computer, sim.session's drivers in the simulator): one reading at a time, no I/O.

Per signal, in this order:

1. ``corrected = gain x raw + offset`` (SI inside; the offset key carries its unit): the angles'
   eq. 6.1 (``theta1_gain``, ``theta1_offset_deg``), the extensions' (``x1_gain``, ``x1_offset_m``),
   each pressure transducer's gain and zero (``p1a_gain``, ``p1a_offset_bar``, ...).
2. The channel's alignment delay ``<signal>_delay_s``: the corrected reading is published that
   much later, stamped as if measured then.

Why a delay key holds a channel back rather than correcting a late one: a sensor that reports
late (a transducer's filter, a CAN node's frame time) cannot be advanced causally; the firmware
only ever has its past. What goes wrong with a late channel is that readings of different
instants are combined as if simultaneous (the payload's torque from the pressures at an angle
they were not measured at). The causal correction is to delay the channels that are early by
the lateness of the late one, so every tick's readings are of the same instant again. This is
what ``felfw identify``'s ``time_delay`` family means (felfw.estimation.identified.shifted:
``pressure_lag_s`` > 0, the pressures lag the angles, is corrected by reading the angles
``pressure_lag_s`` later), so it maps to ``theta1_delay_s = theta2_delay_s = pressure_lag_s``
(and a negative lag to the cylinder pressures' delays). The price: every reader of a delayed
channel, ESL included, sees it that much later, which is why the schema bounds a delay to a
few tens of ms (felfw.config.schema.MAX_DELAY_S).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, Mapping

# signal -> (the unit its offset key is written in, that unit in SI)
OFFSET_UNITS: dict[str, tuple[str, float]] = {
    "theta1": ("deg", math.pi / 180.0), "theta2": ("deg", math.pi / 180.0),
    "x1": ("m", 1.0), "x2": ("m", 1.0),
    **{p: ("bar", 1e5) for p in ("p1a", "p1b", "p2a", "p2b", "ps", "ppb")},
}
CALIBRATED = tuple(OFFSET_UNITS)
IDENTITY = (1.0, 0.0)


def _getter(cal: Any):
    if isinstance(cal, Mapping):
        return lambda key, default: float(cal.get(key, default))
    return lambda key, default: float(getattr(cal, key, default))


def gain_offset(cal: Any, signal: str) -> tuple[float, float]:
    """(gain, offset in SI) of one signal from a calibration section or a mapping of its keys
    (a key not there: the identity)."""
    unit, si = OFFSET_UNITS[signal]
    get = _getter(cal)
    deg = unit == "deg"  # math.radians, as the angles were always converted: the same bits
    offset = get(f"{signal}_offset_{unit}", 0.0)
    return get(f"{signal}_gain", 1.0), (math.radians(offset) if deg else offset * si)


def corrections(cal: Any, signals=CALIBRATED) -> dict[str, tuple[float, float]]:
    """(gain, offset SI) of each of signals that has calibration keys."""
    return {s: gain_offset(cal, s) for s in signals if s in OFFSET_UNITS}


def delays(cal: Any, signals=CALIBRATED) -> dict[str, float]:
    """The channels the drivers hold back, and by how long (s); the others are not listed."""
    get = _getter(cal)
    out = {s: get(f"{s}_delay_s", 0.0) for s in signals if s in OFFSET_UNITS}
    return {s: d for s, d in out.items() if d > 0.0}


class DelayLine:
    """One channel held back by delay_s: a sample stamped s is released at the first look at
    t >= s + delay_s, and stands for the instant s + delay_s (as a channel that late would have
    reported it). When several become due at one look, the newest is released, the others are
    passed over, as a reader polling the channel then would see."""

    # stamps are tick times (k / rate): 0.05 s of a 100 Hz tick must release on tick 5, not 6
    _EPS_S = 1e-9

    def __init__(self, delay_s: float) -> None:
        self.delay_s = float(delay_s)
        self._queue: deque[tuple[float, float]] = deque()
        self.last_stamp = -math.inf

    def push(self, stamp: float, value: float) -> None:
        self._queue.append((stamp, value))
        self.last_stamp = stamp

    def release(self, t: float) -> tuple[float, float] | None:
        """(stamp + delay, value) of the newest sample due at t, or None when none is due."""
        q, due = self._queue, None
        while q and q[0][0] + self.delay_s <= t + self._EPS_S:
            due = q.popleft()
        return None if due is None else (due[0] + self.delay_s, due[1])

    def clear(self) -> None:
        """Forget what is held (the channel went invalid: nothing from before may come out later)."""
        self._queue.clear()
        self.last_stamp = -math.inf
