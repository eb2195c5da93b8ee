"""ESL performance figures of issue 4, from a run's samples (no I/O).

- steady-state error: max |gamma - gamma_ref| over the constant-velocity part: the driver's
  boom command has been constant, the boom moving in its direction at >= min_rate (so an end
  stop reached with the joystick still held ends the window), the tool clear of its own end
  stop (where ESL's end-stop guard holds it and no law can keep gamma) and ESL engaged, all for
  settle_s (STEADY_SETTLE_S); per direction of the command
  (lowering < 0, lifting > 0). A run with no such motion window (the pulsed profile) reports
  its standstill after the motion instead, so every cell has a figure; `steady_window` says which.
- transient peak and RMS of the error while engaged;
- oscillation: zero crossings of the error per second, a crossing counted only when the
  error passes from below -h to above +h or back (h = hysteresis), so sensor-noise wiggles
  around a settled zero do not count;
- valve activity: total variation of the tilt command u2 per second (1/s);
- tilt saturation: the share of the time the driver commands the boom with the tilt at full
  opening: a cell where it is large is flow-limited (thesis 4.2), no tilt law levels there.

SteadyErrorTracker is fed one sample at a time: the ESL plugin uses it online for
`felfw run --json`, and cell_metrics() runs the same tracker over recorded arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

DIRECTIONS = ("lowering", "lifting", "standstill")
# The simulated boom reaches its lowering speed (within 10 %, ESL off) 1.5-2.6 s after a command
# step, later only when flow-limited (docs/esl.md): the constant-velocity part starts 2 s after.
STEADY_SETTLE_S = 2.0


@dataclass
class SteadyErrorTracker:
    settle_s: float = STEADY_SETTLE_S  # s after the last command change (or engagement) before a window counts
    command_tolerance: float = 1e-3  # a change of the boom command smaller than this is no change
    deadband: float = 0.05  # boom command that counts as standstill
    min_rate: float = math.radians(1.0)  # rad/s: slower than this the boom is not moving
    worst: dict[str, float] = field(default_factory=lambda: {d: math.nan for d in DIRECTIONS})  # rad
    _since: float = math.nan
    _joy: float = math.nan
    _moved: bool = False

    def update(self, t: float, joy_boom: float, error: float, engaged: bool, boom_rate: float = math.nan,
               tool_free: bool = True) -> None:
        """boom_rate (rad/s, the true or estimated theta1_dot); NaN = trust the command alone.
        tool_free: the tool has stroke left to level (False near its end stop, where the end-stop
        guard holds it and no law can keep gamma: the window ends, as at a boom end stop)."""
        if not engaged or not tool_free or not math.isfinite(error) or not math.isfinite(joy_boom):
            self._since = math.nan
            return
        deadband = self.deadband
        direction = "lifting" if joy_boom > deadband else ("lowering" if joy_boom < -deadband else "standstill")
        if boom_rate == boom_rate and direction != "standstill":
            consistent = abs(boom_rate) >= self.min_rate and (boom_rate > 0) == (joy_boom > 0)
        else:  # standstill windows follow the command: the boom may still ring after a stop
            consistent = True
        if not consistent:
            self._since = math.nan
            return
        if self._since != self._since or abs(joy_boom - self._joy) > self.command_tolerance:
            self._since, self._joy = t, joy_boom
        if direction != "standstill":
            self._moved = True
        elif not self._moved:
            return  # standstill before any motion says nothing about levelling
        if t - self._since >= self.settle_s:
            e = abs(error)
            w = self.worst[direction]
            self.worst[direction] = e if w != w else max(w, e)

    def steady_error(self) -> tuple[float, str]:
        """(rad, window): the motion windows' worst, else the standstill after motion."""
        moving = [self.worst[d] for d in ("lowering", "lifting") if self.worst[d] == self.worst[d]]
        if moving:
            return max(moving), "motion"
        return self.worst["standstill"], "standstill"

    def report_deg(self) -> dict[str, float | None]:
        return {d: (None if v != v else round(math.degrees(v), 4)) for d, v in self.worst.items() if d != "standstill"}


def zero_crossings(error: np.ndarray, hysteresis: float) -> int:
    state, n = 0, 0
    for e in error:
        s = 1 if e > hysteresis else (-1 if e < -hysteresis else 0)
        if s and state and s != state:
            n += 1
        if s:
            state = s
    return n


def cell_metrics(t: np.ndarray, error: np.ndarray, u2: np.ndarray, joy_boom: np.ndarray, engaged: np.ndarray,
                 settle_s: float = STEADY_SETTLE_S, hysteresis: float = math.radians(0.02),
                 boom_rate: np.ndarray | None = None, tool_free: np.ndarray | None = None) -> dict[str, float | str | None]:
    """The figures of one controller x scenario cell. error = gamma - gamma_ref (rad);
    boom_rate: theta1_dot (rad/s) for the window rule, None = the command alone; tool_free:
    where the tool has stroke left to level (None = everywhere)."""
    tracker = SteadyErrorTracker(settle_s=settle_s)
    rates = np.full(t.size, np.nan) if boom_rate is None else boom_rate
    free = np.ones(t.size, dtype=bool) if tool_free is None else tool_free.astype(bool)
    for ti, j, e, g, w, f in zip(t, joy_boom, error, engaged, rates, free, strict=True):
        tracker.update(float(ti), float(j), float(e), bool(g), float(w), bool(f))
    on = engaged.astype(bool) & np.isfinite(error)
    if on.sum() < 2:
        return {"steady_error_deg": None, "peak_error_deg": None, "rms_error_deg": None, "oscillation_hz": None,
                "valve_activity": None, "steady_window": None, "steady_lowering_deg": None, "steady_lifting_deg": None,
                "tilt_saturated_pct": None, "tool_at_stop_pct": None}
    e = error[on]
    commanded = on & (np.abs(joy_boom) > tracker.deadband)
    duration = float(t[on][-1] - t[on][0])
    steady, window = tracker.steady_error()
    per_dir = tracker.report_deg()

    def deg(v):
        return None if v is None or v != v else round(math.degrees(v), 4)

    return {
        "steady_error_deg": deg(steady),
        "peak_error_deg": deg(float(np.abs(e).max())),
        "rms_error_deg": deg(float(np.sqrt(np.mean(e * e)))),
        "oscillation_hz": round(zero_crossings(e, hysteresis) / duration, 4) if duration > 0 else None,
        "valve_activity": round(float(np.abs(np.diff(u2[on])).sum()) / duration, 4) if duration > 0 else None,
        "steady_window": window,
        "steady_lowering_deg": per_dir["lowering"],
        "steady_lifting_deg": per_dir["lifting"],
        "tilt_saturated_pct": (round(100.0 * float(np.mean(np.abs(u2[commanded]) >= 0.999)), 1)
                               if commanded.any() else None),
        "tool_at_stop_pct": (round(100.0 * float(np.mean(~free[commanded])), 1) if commanded.any() else None),
    }
