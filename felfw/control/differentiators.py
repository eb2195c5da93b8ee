"""Numerical differentiators of thesis section 6.2, for any sampled signal (no I/O).

Both share one small interface (Differentiator): ``reset(y0, dy0)``, ``update(y) -> derivative``
once per sample, and the attributes ``value`` / ``derivative`` (units of y and y per second).

- HighGainObserver: eq. 6.2-6.3 with delta = 0, epsilon = 1 and k2 = k1^2/4 (critical
  damping: the double pole sits at -k1/2 rad/s), so k1 is the one tuning parameter.
  Discretised exactly (zero-order hold, felfw.control.discrete): the observer is linear.
- SuperTwistingDifferentiator: eq. 6.4-6.5 with L > |d2y/dt2|. Discretised implicitly
  (the sign and the square root are evaluated at the new error, solved in closed form):
  an explicit Euler step of the super-twisting law chatters numerically with amplitude
  ~ L dt^2 around the sliding set even on a noise-free signal, while the implicit step
  lands on e = 0 exactly once it can and keeps the derivative estimate quiet at rest
  (Brogliato, Polyakov & Efimov 2020 describe this property of the implicit map).
"""

from __future__ import annotations

import math

from felfw.control.discrete import zoh


class Differentiator:
    """Shared state and first-sample handling: starts at rest on the first sample."""

    def __init__(self, dt: float) -> None:
        if not dt > 0:
            raise ValueError(f"sample period dt = {dt!r} s: expected > 0")
        self.dt = float(dt)
        self.value = math.nan
        self.derivative = 0.0

    def reset(self, y0: float, dy0: float = 0.0) -> None:
        self.value = float(y0)
        self.derivative = float(dy0)

    def update(self, y: float) -> float:
        """Take the newest sample y and return the derivative estimate (units of y per s)."""
        if self.value != self.value:
            self.reset(y)
        self._step(y)
        return self.derivative

    def _step(self, y: float) -> None:  # pragma: no cover
        raise NotImplementedError


class HighGainObserver(Differentiator):
    """Second-order high-gain observer used as a differentiator (eq. 6.2-6.3, delta = 0).

    d(x1)/dt = -(k1/eps) (x1 - y) + x2,   d(x2)/dt = -(k2/eps^2) (x1 - y)
    k1 in rad/s (1/s); default k2 = k1^2/4 (1/s^2) and eps = 1 as in the thesis.
    """

    def __init__(self, k1: float, dt: float, k2: float | None = None, epsilon: float = 1.0) -> None:
        if not k1 > 0:
            raise ValueError(f"high-gain observer k1 = {k1!r}: expected > 0 (1/s)")
        if not epsilon > 0:
            raise ValueError(f"high-gain observer epsilon = {epsilon!r}: expected > 0")
        self.k1 = float(k1)
        self.k2 = float(k1 * k1 / 4.0 if k2 is None else k2)
        if not self.k2 > 0:
            raise ValueError(f"high-gain observer k2 = {k2!r}: expected > 0 (1/s^2)")
        super().__init__(dt)
        self.epsilon = float(epsilon)
        a1, a2 = self.k1 / epsilon, self.k2 / epsilon**2
        ad, bd = zoh([[-a1, 1.0], [-a2, 0.0]], [[a1], [a2]], dt)
        # plain floats: a 2x2 step in Python floats is ~10x faster than numpy on tiny arrays
        (self._a11, self._a12), (self._a21, self._a22) = ad.tolist()
        self._b1, self._b2 = bd[:, 0].tolist()

    def update(self, y: float) -> float:
        """Differentiator.update in one Python call, not two (no _step): five of these a firmware
        tick (ESL's boom rate, the flow limiter's and payload's cylinder rates)."""
        x1 = self.value
        if x1 != x1:  # Differentiator's first sample: start at rest on it
            self.reset(y)
            x1 = self.value
        x2 = self.derivative
        self.value = self._a11 * x1 + self._a12 * x2 + self._b1 * y
        self.derivative = d = self._a21 * x1 + self._a22 * x2 + self._b2 * y
        return d


class SuperTwistingDifferentiator(Differentiator):
    """Super-twisting (Levant) differentiator, eq. 6.4-6.5.

    d(x1)/dt = -l1 sqrt(L) |e|^(1/2) sign(e) + x2,   d(x2)/dt = -l2 L sign(e),   e = x1 - y
    L (units of y per s^2) must exceed the largest |d2y/dt2|; l1 = 1.5 and l2 = 1.1 as in 6.4-6.5.
    """

    def __init__(self, lipschitz: float, dt: float, lambda1: float = 1.5, lambda2: float = 1.1) -> None:
        if not lipschitz > 0:
            raise ValueError(f"super-twisting differentiator L = {lipschitz!r}: expected > 0 (bound on |d2y/dt2|)")
        super().__init__(dt)
        self.lipschitz = float(lipschitz)
        self._a1 = lambda1 * math.sqrt(lipschitz)
        self._a2 = lambda2 * lipschitz

    def _step(self, y: float) -> None:
        h, a1, a2 = self.dt, self._a1, self._a2
        # implicit Euler: e+ = r - h^2 a2 s - h a1 |e+|^(1/2) s with s in sign(e+)
        r = self.value + h * self.derivative - y
        edge = h * h * a2
        if r > edge:
            z = 0.5 * (-h * a1 + math.sqrt(h * h * a1 * a1 + 4.0 * (r - edge)))
            e_new, s = z * z, 1.0
        elif r < -edge:
            z = 0.5 * (-h * a1 + math.sqrt(h * h * a1 * a1 + 4.0 * (-r - edge)))
            e_new, s = -z * z, -1.0
        else:
            e_new, s = 0.0, r / edge  # on the sliding set: the set-valued sign takes the value that keeps e = 0
        self.derivative -= h * a2 * s
        self.value = y + e_new
