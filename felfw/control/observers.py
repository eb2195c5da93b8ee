"""The disturbance observer of ADRC and of the thesis's proposed controller (no I/O).

The tilt loop seen from the implement angle is first order (eq. 3.12 mapped through h2):

    d(gamma)/dt = b(x) Psi(u2) + theta1_dot - kappa fh2_dot / eta = p + q + d

with p the tilt rate the valve gives at the nominal gain b0, q the part of the disturbance
that is known (the measured boom rate, when feed-forward is on) and d the rest (the boom
rate otherwise, the gain error (b - b0) Psi, the force-rate term). The extended-state
observer estimates z1 ~ gamma and z2 ~ d from the measured gamma and the known inputs.

Its two gains follow the thesis's high-gain-observer parametrisation (section 6.2):
l1 = k1 = 2 w_o, l2 = k2 = k1^2/4 = w_o^2, a double pole at -w_o: one tuning parameter.
"""

from __future__ import annotations

import math

from felfw.control.discrete import zoh


class ActuatorModel:
    """What the tilt section does with a rate demand before the cylinder moves: the command
    is applied one tick later (the plant reads the previous tick's u2) and the spool follows
    it with a first-order lag (hydraulics.spool_time_constant_s). Feeding the observer this
    lagged rate instead of the raw demand keeps the known actuator dynamics out of z2, which
    would otherwise turn every fast command change into a fake disturbance."""

    def __init__(self, time_constant_s: float, dt: float, delay_ticks: int = 1) -> None:
        if time_constant_s < 0:
            raise ValueError(f"spool time constant {time_constant_s!r} s: expected >= 0")
        self._a = math.exp(-dt / time_constant_s) if time_constant_s > 0 else 0.0
        self._queue = [0.0] * max(0, int(delay_ticks))
        self.rate = 0.0

    def reset(self, rate: float = 0.0) -> None:
        self._queue = [rate] * len(self._queue)
        self.rate = rate

    def push(self, demand: float) -> float:
        """Take this tick's applied demand (rad/s), return the rate reaching the cylinder now."""
        if self._queue:
            self._queue.append(demand)
            demand = self._queue.pop(0)
        self.rate = self._a * self.rate + (1.0 - self._a) * demand
        return self.rate


class ExtendedStateObserver:
    """Linear ESO for a first-order plant with a lumped disturbance, bandwidth w_o (rad/s):

    dz1/dt = z2 + u + 2 w_o (y - z1),   dz2/dt = w_o^2 (y - z1)

    y: measured output (rad), u: known input rate (rad/s). Discretised with a zero-order hold
    on (y, u), like the high-gain observer (felfw.control.discrete)."""

    def __init__(self, bandwidth: float, dt: float) -> None:
        if not bandwidth > 0:
            raise ValueError(f"observer bandwidth {bandwidth!r} rad/s: expected > 0")
        w = float(bandwidth)
        self.bandwidth = w
        l1, l2 = 2.0 * w, w * w
        ad, bd = zoh([[-l1, 1.0], [-l2, 0.0]], [[l1, 1.0], [l2, 0.0]], dt)
        (self._a11, self._a12), (self._a21, self._a22) = ad.tolist()
        (self._by1, self._bu1), (self._by2, self._bu2) = bd.tolist()
        self.z1 = 0.0
        self.z2 = 0.0

    def reset(self, y: float, disturbance: float = 0.0) -> None:
        self.z1 = float(y)
        self.z2 = float(disturbance)

    def update(self, y: float, u: float) -> float:
        """Advance one period with the newest measurement y and the known input u over it;
        return the disturbance estimate z2 (rad/s)."""
        z1, z2 = self.z1, self.z2
        self.z1 = self._a11 * z1 + self._a12 * z2 + self._by1 * y + self._bu1 * u
        self.z2 = self._a21 * z1 + self._a22 * z2 + self._by2 * y + self._bu2 * u
        return self.z2
