"""Online payload estimation: the calibrated quasi-static model (felfw.estimation.quasi_static)
fed sample by sample into a scalar RLS with forgetting (felfw.estimation.rls).

Per tick: the boom speed decides whether the motion is steady (the quasi-static model holds);
only steady samples update the estimate, so holds, starts and stops cannot wind the covariance
up. A new fill resets the estimate: entering the fill zone at the bottom of the boom stroke
(where the implement meets the pile and the ground pushes on it), tipping the load out
(the world tool angle falling well below where it was weighed), or an explicit reset.

The regression is normalised by the calibration's residual RMS sigma of the motion's direction,
y/sigma = m r/sigma + e, so P is the payload variance in kg^2 for white residuals; the
standard deviation multiplies it by the samples per independent one that the calibration's
residuals measured (their Newey-West long-run variance; correlation_s for calibration files
without it). On top: the calibration's own parameter uncertainty, propagated, and its run-to-run
model error (the calibration runs' mean residuals beyond their noise), which no averaging within
one run removes (felfw.estimation.quasi_static.calibrate).
"""

from __future__ import annotations

import math
from collections import deque
from itertools import islice
from dataclasses import dataclass

import numpy as np

from felfw.estimation.motion import RegionCriteria, at_relief, relief_limit_Pa
from felfw.estimation.quasi_static import CHAMBERS, LiftCalibration, QuasiStaticModel, saturation_band_std_Pa, window_saturation
from felfw.estimation.rls import ScalarRecursiveLeastSquares


@dataclass(frozen=True)
class OnlineSettings:
    """forgetting: RLS lambda per sample (0.998 at 100 Hz remembers ~5 s).
    window_s: speed history that judges steadiness (first half vs second half).
    settle_s: steady this long before the first update (pressures settle after the speed).
    min_speed_rad_s: as the offline RegionCriteria.
    max_speed_spread: relative difference allowed between the two halves' mean speeds (a start
        or a stop changes the speed by far more within 0.15 s; the lever arm's slow drift doesn't).
    max_accel_rad_s2: and the boom acceleration that difference means, at most the offline
        regions' limit (RegionCriteria): the inertia terms online use the window's central
        difference of the speed, which a fast lift's 0.5-1 s deceleration into its stop (which
        the relative spread alone lets through) changes within the window: it would enter the
        last updates before the display holds.
    fill_zone_deg: the lowest part of the boom stroke where the implement fills (reset, no updates).
    dump_deg: a world tool-angle drop (gamma) this large below the weighing angle means the load was tipped out.
    min_steady_s: steady updates since the reset before the estimate is trusted.
    max_std_fs_pct: ... and its standard deviation below this (% of full scale).
    correlation_s: residual correlation time used by the standard deviation when the calibration
        does not give its own (files written before it did).
    relief_margin_bar: as the offline RegionCriteria: a sample whose driving lift chamber reads
        within this of the relief setting breaks the steady motion (settle_s again after it).
    """

    forgetting: float = 0.998
    window_s: float = 0.3
    settle_s: float = 0.3
    min_speed_rad_s: float = RegionCriteria.min_speed_rad_s  # the offline regions' floor
    max_speed_spread: float = 0.25
    max_accel_rad_s2: float = RegionCriteria.max_accel_rad_s2
    fill_zone_deg: float = 6.0
    dump_deg: float = 30.0
    min_steady_s: float = 1.0
    max_std_fs_pct: float = 0.5
    correlation_s: float = 0.1
    relief_margin_bar: float = RegionCriteria.relief_margin_bar


class SteadyMotionDetector:
    """Steady boom motion from a speed stream: the mean speeds of the two halves of the last
    window agree within max_speed_spread, share a sign and exceed min_speed."""

    def __init__(self, dt: float, s: OnlineSettings) -> None:
        self.n = max(4, int(round(s.window_s / dt)))
        self.buf: deque[float] = deque(maxlen=self.n)
        self.min_speed = s.min_speed_rad_s
        self.spread = s.max_speed_spread
        self.dt = dt
        self.max_dv = s.max_accel_rad_s2 * (self.n // 2) * dt  # the halves' centres are n/2 samples apart
        self.settle_ticks = int(round(s.settle_s / dt))
        self.steady_ticks = 0
        self.halves = (math.nan, math.nan)

    def reset(self) -> None:
        self.buf.clear()
        self.steady_ticks = 0
        self.halves = (math.nan, math.nan)  # the window's halves' mean speeds, as last judged

    def half_means(self, buf: deque | None = None) -> tuple[float, float]:
        """The mean speeds of the window's (or of buf's, as long) older and newer halves. Correctly
        rounded sums (fsum): within n/2 ulp of the mean of the numpy mean this replaced
        (tests/payload/test_online.py)."""
        buf = self.buf if buf is None else buf
        h = self.n // 2
        return math.fsum(islice(buf, h)) / h, math.fsum(islice(buf, h, None)) / (self.n - h)

    def centre_acceleration(self, buf: deque | None = None) -> float:
        """The acceleration at the window's centre (rad/s^2): the halves' mean speeds differ by
        it times the n/2 samples between their centres (a central difference, so it belongs to
        the sample the estimator uses, half a window late). Without buf: the window's, from the
        halves update() has just judged."""
        a, b = self.halves if buf is None else self.half_means(buf)
        return (b - a) / ((self.n // 2) * self.dt)

    def update(self, speed: float, usable: bool = True) -> int:
        """+1 / -1 when steady lifting / lowering has lasted settle_s, else 0; a sample that is
        not usable (at relief) breaks the steady motion as a speed change would."""
        self.buf.append(speed)
        direction = 0
        if usable and len(self.buf) == self.n:
            self.halves = a, b = self.half_means()
            mean = 0.5 * (a + b)
            if a * b > 0 and abs(mean) >= self.min_speed and abs(a - b) <= min(self.spread * abs(mean), self.max_dv):
                direction = 1 if mean > 0 else -1
        if direction == 0 or (self.steady_ticks and direction != self._dir):
            self.steady_ticks = 0
        if direction:
            self._dir = direction
            self.steady_ticks += 1
        return direction if self.steady_ticks > self.settle_ticks else 0


# numpy's dot of float64 vectors shorter than this sums their products left to right from +0.0
# on this machine (OpenBLAS's ddot vectorises blocks of 16; measured, tests/payload/test_one_sample.py)
SEQUENTIAL_DOT_BELOW = 16


def _dot(x: list, w: list) -> float:
    """x . w with numpy's bits: in floats where numpy sums sequentially (a steady tick's ten
    columns), numpy's own dot above."""
    if len(x) >= SEQUENTIAL_DOT_BELOW:
        return float(np.array(x) @ np.array(w))
    acc = 0.0
    for a, b in zip(x, w):
        acc += a * b
    return acc


@dataclass(slots=True)  # one a tick: slots build faster and touch no instance dict
class OnlineState:
    estimate_kg: float
    std_kg: float
    valid: bool
    steady: int  # +1 lifting, -1 lowering, 0 not steady
    resets: int


class OnlinePayloadEstimator:
    """One calibrated method, updated per sample. Pure: no I/O, no clock of its own."""

    def __init__(
        self,
        model: QuasiStaticModel,
        calibration: LiftCalibration,
        dt: float,
        boom_min_rad: float,
        settings: OnlineSettings = OnlineSettings(),
        relief_Pa: float | None = None,
    ) -> None:
        """relief_Pa: the lift's relief setting (the machine config's, PayloadRegressors.relief_pressure_Pa);
        None: no sample is taken as at relief."""
        self.model = model
        self.cal = calibration
        self.s = settings
        self.dt = dt
        # the noise prior of each motion: its own calibration residual RMS, not the pooled one
        # (felfw.estimation.quasi_static.calibrate); var_e then learns the run's own
        self.sigma = {d: max(calibration.direction_rms_Nm(d), 1.0) for d in (1, -1)}
        fs = model.terms.full_scale_kg
        self.full_scale_kg = fs
        self.rls = ScalarRecursiveLeastSquares(settings.forgetting, p0=fs * fs, p_max=fs * fs)
        self.detector = SteadyMotionDetector(dt, settings)
        self.fill_below = boom_min_rad + math.radians(settings.fill_zone_deg)
        self.dump_rad = math.radians(settings.dump_deg)
        self.max_std_kg = settings.max_std_fs_pct * fs / 100.0  # a trusted estimate's largest std
        self.relief_limit = relief_limit_Pa(relief_Pa, settings.relief_margin_bar)
        # the transducers' range floor: saturated readings (quasi_static.window_saturation)
        # (the declared model's and an identified one's alike: both read the chambers through
        # QuasiStaticModel.regression, whose own test on one sample would call every reading at the
        # floor saturated, a clipped chamber near it too)
        self.pressure_floor = getattr(model.terms, "pressure_floor_Pa", None)
        self.pressure_noise = getattr(model.terms, "pressure_noise_Pa", None)
        self.band_std = saturation_band_std_Pa(calibration, self.pressure_floor)  # Pa per parameter, mostly zeros
        self.has_band = bool(self.band_std.any())
        # samples per independent one, per direction: as the calibration's residuals measured it
        # (their Newey-West long-run variance), else correlation_s of samples
        fallback = max(1.0, settings.correlation_s / dt)
        self.n_corr = {d: max(1.0, calibration.correlation_samples_by_direction.get(d, fallback)) for d in (1, -1)}
        self.run_bias = {d: calibration.run_bias_rms_by_direction_Nm.get(d, 0.0) for d in (1, -1)}
        self.resets = 0
        self._alpha = 1.0 - settings.forgetting  # residual variance with the RLS's own memory
        # A sample is used once the speed window centred on it is steady: the detector judges
        # the window that ends now, so the sample in its middle is used, half a window late.
        # That keeps the last samples before a stop (inertia, pressure transient) out.
        self.delay = self.detector.n // 2
        # the motions the calibration can weigh (paper-c has no friction, so either)
        self.weighs = tuple(d for d in (1, -1) if d in calibration.directions or model.method == "paper-c")
        self.theta = calibration.theta.tolist()  # for the float dot product of every steady tick (_dot)
        self.reset()

    def reset(self) -> None:
        """A new fill: forget the payload."""
        self.rls.reset()
        self.detector.reset()
        self.tool_speeds: deque[float] = deque(maxlen=self.detector.n)  # theta2_dot, as the detector's window
        # the samples not yet weighed: (theta1, theta2, theta1_dot, theta2_dot, pitch, roll, temperature, gamma)
        self.pending: deque[tuple] = deque(maxlen=self.delay + 1)
        # and their chamber readings (p1a, p1b, p2a, p2b), sample for sample: the window
        # window_saturation looks at on every steady tick, without slicing it out of pending there
        self.pending_pressures: deque[tuple] = deque(maxlen=self.delay + 1)
        # the chamber readings of the samples before pending[0]: with pending, the 0.3 s window
        # centred on the sample weighed, as offline (quasi_static.saturation): a chamber whose
        # readings sit at the floor 92 % of the time fills a window of 16 with them by chance
        # 26 % of the time, one of 31 7 %
        self.weighed_pressures: deque[tuple] = deque(maxlen=self.delay)
        self.var_e = 1.0
        self.steady_updates = 0
        self.sum_rX = [0.0] * len(self.theta)  # floats: ten of them updated a steady tick, cheaper than numpy's calls
        self.sum_rr = 0.0
        self.n_corr_used = 1.0  # the largest of the directions weighed since the reset
        self.run_bias_used = 0.0  # ... and of their run-to-run model error, N m
        self.sum_r = 0.0
        self.gamma_weighed: float | None = None
        self.in_fill_zone = False
        self.resets += 1
        self._settle()

    def _settle(self) -> None:
        """The estimate, its std and whether they are trusted (in_fill_zone aside): they change
        only with a reset and an update, so they are computed there, not per tick."""
        self._std_now = std = self._std()
        self._estimate = self.rls.x if self.steady_updates else math.nan
        self._trusted = bool(self.steady_updates * self.dt >= self.s.min_steady_s and std <= self.max_std_kg)

    def _std(self) -> float:
        if self.steady_updates == 0:
            return self.full_scale_kg
        var = self.rls.p * self.var_e * self.n_corr_used
        if self.sum_rr > 0:
            neg = -self.sum_rr  # s / -sum_rr = -(s / sum_rr) exactly (rounding is symmetric); numpy's division's bits
            g = np.array([s / neg for s in self.sum_rX])
            # np.dot: the same BLAS gemv and dot as g @ cov @ g, without matmul's ufunc machinery (0.6 us of 1.7
            # warm; cold in the 100 Hz loop the quadratic form was 16 % of the plugin's tick)
            var += float(np.dot(np.dot(g, self.cal.cov), g))
            # a torque error b that lasts the whole run moves the least-squares m by b sum(r) / sum(r^2)
            var += (self.run_bias_used * self.sum_r / self.sum_rr) ** 2
            if self.has_band:  # the pressure behind saturated readings (quasi_static.saturation_band_std_Pa)
                var += float(np.sum((g * self.band_std) ** 2))
        return math.sqrt(var)

    def step(self, theta1, theta2, p1a, p1b, p2a, p2b, theta1_dot, theta2_dot, pitch=0.0, roll=0.0, temperature=math.nan) -> OnlineState:
        gamma = theta1 + theta2 + pitch
        if theta1 < self.fill_below:
            if not self.in_fill_zone:
                self.reset()
                self.in_fill_zone = True
            return self._state(0)
        self.in_fill_zone = False
        if self.gamma_weighed is not None and gamma < self.gamma_weighed - self.dump_rad:
            self.reset()
            return self._state(0)
        # the sample at relief is not used, and neither are the half window before it (still
        # pending) and settle_s after it: the steady motion starts again
        direction = self.detector.update(theta1_dot, not at_relief(theta1_dot, p1a, p1b, self.relief_limit))
        self.tool_speeds.append(theta2_dot)
        pending, pressures = self.pending, self.pending_pressures
        if len(pending) == pending.maxlen:
            self.weighed_pressures.append(pressures[0])
        pending.append((theta1, theta2, theta1_dot, theta2_dot, pitch, roll, temperature, gamma))
        pressures.append((p1a, p1b, p2a, p2b))
        if direction and len(pending) > self.delay and direction in self.weighs:
            th1, th2, v1, v2, pt, rl, temp, gamma = pending[0]
            q1a, q1b, q2a, q2b = pressures[0]
            # floats, not 1-element arrays: felfw.model's float path is several times faster.
            # The accelerations at the used sample (the window's centre): a fast lift speeds up
            # through its stroke as the lift's lever arm shrinks (RL-60 lift-fast: 0.017 rad/s^2),
            # and eq. 3.15's inertia torque of a full load is then ~0.6 % FS of payload torque
            # (the fast 810 kg lift of `felfw identify --sil --loader RL-60`, weighed offline on
            # its last 3 s: 0.55 % FS off with the accelerations, 1.20 without)
            a1 = self.detector.centre_acceleration()
            a2 = self.detector.centre_acceleration(self.tool_speeds)
            sat = None  # the transducers' range unknown: nothing is saturated
            if self.pressure_floor is not None:  # a reading at the floor is saturated where the pending window's are, else clipped (as offline)
                sat, clipped = window_saturation(pressures, self.pressure_floor, self.weighed_pressures, self.pressure_noise)
                if clipped:
                    q1a, q1b, q2a, q2b = (clipped.get(c, q) for c, q in zip(CHAMBERS, (q1a, q1b, q2a, q2b)))
            y, X, r = self.model.regression_one(th1, th2, q1a, q1b, q2a, q2b, v1, v2, a1, a2, pt, rl, temp,
                                                self.cal.directions, sat)
            r = float(r)
            y = float(y) - _dot(X, self.theta)
            sigma = self.sigma[direction]
            phi, yn = r / sigma, y / sigma
            innovation = yn - phi * self.rls.x
            if self.rls.update(phi, yn):
                lam = self.s.forgetting
                # the products and sums of numpy's in-place sum_rX *= lam; sum_rX += r * X
                self.sum_rX = [s * lam + r * x for s, x in zip(self.sum_rX, X)]
                self.sum_rr = lam * self.sum_rr + r * r
                self.steady_updates += 1
                self.n_corr_used = max(self.n_corr_used, self.n_corr[direction])
                self.run_bias_used = max(self.run_bias_used, self.run_bias[direction])
                self.sum_r = lam * self.sum_r + r
                if self.steady_updates > 1:  # the first innovation is the whole payload
                    self.var_e += self._alpha * (min(innovation * innovation, 9.0 * self.var_e) - self.var_e)
                self.gamma_weighed = gamma if self.gamma_weighed is None else max(self.gamma_weighed, gamma)
                self._settle()
        return self._state(direction)

    def _state(self, direction: int) -> OnlineState:
        return OnlineState(self._estimate, self._std_now, self._trusted and not self.in_fill_zone, direction, self.resets)


@dataclass
class ReplayTrace:
    """An online estimator's outputs over a recorded run, one value per sample."""

    t: np.ndarray
    estimate_kg: np.ndarray
    std_kg: np.ndarray
    valid: np.ndarray
    steady: np.ndarray  # +1 / -1 / 0

    @property
    def steady_time_s(self) -> np.ndarray:
        """Cumulated steady (updating) time, s."""
        dt = np.diff(self.t, prepend=self.t[0])
        return np.cumsum(np.where(self.steady != 0, dt, 0.0))


def replay(estimator: OnlinePayloadEstimator, data, differentiator_k1: float = 20.0) -> ReplayTrace:
    """Feed a recorded run (column -> array, SI) sample by sample as the payload.rls plugin
    does: speeds from high-gain observers (eq. 6.2-6.3), pitch/roll/temperature where given."""
    from felfw.control.differentiators import HighGainObserver

    n = len(data["t"])
    h1, h2 = HighGainObserver(differentiator_k1, estimator.dt), HighGainObserver(differentiator_k1, estimator.dt)
    zeros, nans = np.zeros(n), np.full(n, math.nan)
    pitch, roll = data.get("pitch", zeros), data.get("roll", zeros)
    temp = data.get("temperature", nans)
    out = np.empty((n, 4))
    for i in range(n):
        st = estimator.step(
            data["theta1"][i], data["theta2"][i], data["p1a"][i], data["p1b"][i], data["p2a"][i], data["p2b"][i],
            h1.update(data["theta1"][i]), h2.update(data["theta2"][i]), pitch[i], roll[i], temp[i],
        )
        out[i] = (st.estimate_kg, st.std_kg, st.valid, st.steady)
    return ReplayTrace(np.asarray(data["t"]), out[:, 0], out[:, 1], out[:, 2].astype(bool), out[:, 3].astype(int))
