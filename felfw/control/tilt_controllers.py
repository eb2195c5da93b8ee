"""ESL control laws for the tilt section (thesis chapter 4, Papers A and B). No I/O.

Every law maps the implement angle gamma (rad) and its reference to a demanded tilt joint
rate r = d(theta2)/dt (rad/s, + = tilt in); felfw.control.valve turns r into the current.
Working in the rate domain makes the gains physical (1/s, rad/s) and the same on every
loader: the loader-specific valve gain sits in one place, the valve map.

Per tick the supervisor calls ``step(gamma, gamma_ref, r_ff)`` and then
``track(applied, delivered)`` with the rate really applied (after saturation, blending between laws, driver override):
- r_ff is the feed-forward rate (the boom rate compensation through eq. 4.4, 0 when off);
  the plain laws add it; the observer-based laws also tell their observer that -r_ff of
  d(gamma)/dt is a known boom motion, so feed-forward and disturbance estimate never
  compensate the same motion twice;
- track() is both anti-windup and bumpless transfer (Astrom's back-calculation): a state
  that integrates (PI integral, super-twisting nu) is pulled towards the value at which
  the law's own output equals what was applied, with time constant tracking_time_s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from felfw.control.laws import CONTROLLER_NAMES  # noqa: F401  (each law's `name` below is one of them)
from felfw.control.observers import ActuatorModel, ExtendedStateObserver


def sigmoid_sign(x: float, width: float) -> float:
    """sign(x) ~ x / (|x| + width) (eq. 4.26); width 0 gives the relay sign(x), sign(0) = 0."""
    if width > 0.0:
        return x / (abs(x) + width)
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


class TiltController:
    """Common shape of the laws. Subclasses set name and implement _law()."""

    name = ""

    def __init__(self, dt: float) -> None:
        if not dt > 0:
            raise ValueError(f"control period dt = {dt!r} s: expected > 0")
        self.dt = float(dt)
        self.output = 0.0  # last unsaturated demand, rad/s

    def reset(self, gamma: float, r_ff: float = 0.0) -> None:
        """Start from rest at gamma (rad), e.g. when the driver engages ESL."""
        self.output = 0.0

    def step(self, gamma: float, gamma_ref: float, r_ff: float = 0.0) -> float:
        self.output = self._law(gamma, gamma_ref, r_ff)
        return self.output

    def track(self, applied: float, delivered: float) -> None:
        """applied: the rate demand (rad/s) that went out this tick after saturation, blending
        or driver override; delivered: the nominal rate the valve gives for the current sent
        (differs from applied inside an uncompensated dead zone)."""

    def _law(self, gamma: float, gamma_ref: float, r_ff: float) -> float:  # pragma: no cover
        raise NotImplementedError

    def retune(self, gains) -> None:
        """New gains (the law's own dataclass) from the next step on; the state (integral, nu)
        is kept, so u2 moves only by what the new gains make of the same state."""
        self.g = gains


@dataclass
class PGains:
    kp: float = 6.0  # 1/s: closed-loop bandwidth of the rate-domain loop


class PController(TiltController):
    name = "p"

    def __init__(self, dt: float, gains: PGains) -> None:
        super().__init__(dt)
        self.g = gains

    def _law(self, gamma, gamma_ref, r_ff):
        return self.g.kp * (gamma_ref - gamma) + r_ff


@dataclass
class PIGains:
    kp: float = 6.0  # 1/s
    ki: float = 9.0  # 1/s^2
    tracking_time_s: float = 0.05  # back-calculation time constant (anti-windup, bumpless)


class PIController(TiltController):
    name = "pi"

    def __init__(self, dt: float, gains: PIGains) -> None:
        super().__init__(dt)
        self.g = gains
        self.integral = 0.0  # rad/s
        self._error = 0.0

    def reset(self, gamma, r_ff=0.0):
        super().reset(gamma, r_ff)
        self.integral = 0.0

    def _law(self, gamma, gamma_ref, r_ff):
        self._error = gamma_ref - gamma
        return self.g.kp * self._error + self.integral + r_ff

    def track(self, applied, delivered):
        g = self.g
        self.integral += self.dt * (g.ki * self._error + (applied - self.output) / g.tracking_time_s)


@dataclass
class SMCGains:
    k: float = 3.0  # 1/s: linear part
    rho: float = 0.3  # rad/s: switching gain, must dominate the disturbance (the boom rate)
    width: float = math.radians(0.3)  # rad: sigmoid boundary of eq. 4.26


class SlidingModeController(TiltController):
    """First-order SMC with the sigmoid of eq. 4.26. The tilt loop has relative degree one
    in gamma, so the sliding variable is the error itself (eq. 4.16 with x2 absent)."""

    name = "smc"

    def __init__(self, dt: float, gains: SMCGains) -> None:
        super().__init__(dt)
        self.g = gains

    def _law(self, gamma, gamma_ref, r_ff):
        s = gamma_ref - gamma
        return self.g.k * s + self.g.rho * sigmoid_sign(s, self.g.width) + r_ff


@dataclass
class STSMCGains:
    lipschitz: float = 2.0  # rad/s^2: bound on the disturbance's rate of change
    lambda1: float = 1.5
    lambda2: float = 1.1
    tracking_time_s: float = 0.05


class SuperTwistingController(TiltController):
    """Super-twisting SMC: r = l1 sqrt(L) |s|^(1/2) sign(s) + nu, d(nu)/dt = l2 L sign(s),
    s = gamma_ref - gamma (the same parametrisation as the differentiator, eq. 6.4-6.5).
    nu is explicit Euler: it is the integral of a bounded sign, so it cannot blow up."""

    name = "stsmc"

    def __init__(self, dt: float, gains: STSMCGains) -> None:
        super().__init__(dt)
        self.g = gains
        self.nu = 0.0
        self._s = 0.0

    def reset(self, gamma, r_ff=0.0):
        super().reset(gamma, r_ff)
        self.nu = 0.0

    def _law(self, gamma, gamma_ref, r_ff):
        g = self.g
        self._s = s = gamma_ref - gamma
        return g.lambda1 * math.sqrt(g.lipschitz * abs(s)) * sigmoid_sign(s, 0.0) + self.nu + r_ff

    def track(self, applied, delivered):
        g = self.g
        self.nu += self.dt * (g.lambda2 * g.lipschitz * sigmoid_sign(self._s, 0.0) + (applied - self.output) / g.tracking_time_s)


class _ObserverBased(TiltController):
    """A law built on the extended-state observer of felfw.control.observers."""

    def __init__(self, dt: float, observer_bandwidth: float, spool_time_constant_s: float) -> None:
        super().__init__(dt)
        self.eso = ExtendedStateObserver(observer_bandwidth, dt)
        self.actuator = ActuatorModel(spool_time_constant_s, dt, delay_ticks=0)
        self._known = 0.0  # boom rate known from feed-forward over the last period, rad/s

    def reset(self, gamma, r_ff=0.0):
        super().reset(gamma, r_ff)
        self.eso.reset(gamma, 0.0)
        self.actuator.reset(0.0)
        self._known = -r_ff

    def step(self, gamma, gamma_ref, r_ff=0.0):
        # the input over the period that ends with this sample: what the valve gave plus the
        # boom rate feed-forward knew about
        self.eso.update(gamma, self.actuator.rate + self._known)
        self._known = -r_ff
        self.output = self._law(gamma, gamma_ref, r_ff)  # TiltController.step's, one call fewer a tick
        return self.output

    def track(self, applied, delivered):
        self.actuator.push(delivered)

    @property
    def disturbance(self) -> float:
        """Estimated unknown part of d(gamma)/dt, rad/s."""
        return self.eso.z2

    def retune(self, gains) -> None:
        """New gains (the same dataclass), e.g. the payload row picked at engage; the
        observer keeps its estimates."""
        z1, z2 = self.eso.z1, self.eso.z2
        if gains.observer_bandwidth != self.eso.bandwidth:
            self.eso = ExtendedStateObserver(gains.observer_bandwidth, self.dt)
            self.eso.reset(z1, z2)
        self.g = gains


@dataclass
class ADRCGains:
    kp: float = 6.0  # 1/s: controller bandwidth
    observer_bandwidth: float = 20.0  # rad/s


class ADRCController(_ObserverBased):
    """Linear ADRC (Gao): P on the observer's output estimate, minus the estimated disturbance."""

    name = "adrc"

    def __init__(self, dt: float, gains: ADRCGains, spool_time_constant_s: float) -> None:
        super().__init__(dt, gains.observer_bandwidth, spool_time_constant_s)
        self.g = gains

    def _law(self, gamma, gamma_ref, r_ff):
        return self.g.kp * (gamma_ref - self.eso.z1) - self.eso.z2 + r_ff


@dataclass
class ProposedGains:
    k: float = 6.0  # 1/s: proportional gain on the measured error
    observer_bandwidth: float = 20.0  # rad/s: disturbance observer
    rho: float = 0.01  # rad/s: relay amplitude (does not need to dominate the disturbance)
    relay_width: float = math.radians(0.1)  # rad: sigmoid width of the relay (4.26); 0 = pure relay


class ProposedController(_ObserverBased):
    """The thesis's controller for lowering (Paper B): proportional term + disturbance
    observer + relay term; the dead-zone compensation is the valve map's (felfw.control.valve).
    The relay only has to beat the observer's residual error, not the disturbance: that is
    what lets it stay small enough not to chatter on a valve with a slow commutation."""

    name = "proposed"

    def __init__(self, dt: float, gains: ProposedGains, spool_time_constant_s: float) -> None:
        super().__init__(dt, gains.observer_bandwidth, spool_time_constant_s)
        self.g = gains

    def _law(self, gamma, gamma_ref, r_ff):
        g = self.g
        err = gamma_ref - gamma
        return g.k * err - self.eso.z2 + r_ff + g.rho * sigmoid_sign(err, g.relay_width)
