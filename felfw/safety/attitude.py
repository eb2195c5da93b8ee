"""A stuck attitude angle, found against the IMU's rate of turn (issue 8). No I/O.

A tractor standing or driving on flat ground has a constant pitch, so bit-identical samples are
no sign of a fault (a noise-free reading stays bit-identical), unlike the loader's angle
sensors, whose noise exceeds their resolution. A stuck pitch shows only while the tractor
rotates: a fresh sample equal to the previous one although the gyro about the same axis turned
by more than `rotation_min` since that previous sample. The sign convention of the gyro axis
does not matter (the magnitude is compared), so a mirrored mounting needs no setting.
"""

from __future__ import annotations

import math


class StuckAgainstRate:
    def __init__(self, rotation_min: float, memory_s: float = 1.0) -> None:
        """rotation_min: rad of rotation the angle must follow; memory_s: the rotation counts as
        a leaky integral with this time constant, so a gyro bias b adds only b x memory_s."""
        if not rotation_min > 0 or not memory_s > 0:
            raise ValueError(f"stuck-against-rate: rotation_min {rotation_min!r} rad and memory_s {memory_s!r} s must be > 0")
        self.rotation_min = float(rotation_min)
        self.memory_s = float(memory_s)
        self.reset()

    def reset(self) -> None:
        self.last: float | None = None
        self.turned = 0.0  # rad: leaky integral of the rate since the angle last changed
        self.stuck = False

    def check(self, value: float, fresh: bool, rate: float | None, dt: float) -> bool:
        """Per tick: the angle (rad), whether its sample is new this tick, the rate (rad/s) or
        None when unknown, the tick (s). True while the angle is stuck."""
        if rate is None or not math.isfinite(rate):
            self.turned, self.stuck = 0.0, False
        else:
            self.turned += rate * dt - self.turned * dt / self.memory_s
        if fresh:
            if self.last is None or value != self.last:
                self.last, self.turned, self.stuck = value, 0.0, False
            else:
                self.stuck = abs(self.turned) > self.rotation_min
        return self.stuck


__all__ = ["StuckAgainstRate"]
