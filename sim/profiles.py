"""Time profiles for the scripted driver and the environment (joystick, rpm, payload, slope, oil
temperature). A profile is written in a scenario as one of

    0.5                                   a constant
    {points: [[t, v], ...]}               piecewise linear, held before the first and after the last point
    {steps: [[t, v], ...]}                held from each t until the next (zero-order hold)
    {pulses: {start_s, period_s, width_s, amplitude, count, base}}   the aggressive pulses of thesis 4.1
    {csv: file.csv}                       columns t, value (linear), path relative to the scenario file

Values may be names that a `resolve` callable maps to numbers (payload: empty, half, full).
"""

from __future__ import annotations

import bisect
import csv
import math
from pathlib import Path
from typing import Any, Callable

from felfw.errors import ConfigError


class Profile:
    """value(t): a scalar function of time (s)."""

    def value(self, t: float) -> float:  # pragma: no cover - interface
        raise NotImplementedError


class Constant(Profile):
    def __init__(self, v: float) -> None:
        self.v = v

    def value(self, t: float) -> float:
        return self.v


class Points(Profile):
    """Piecewise linear through (t, v) points; steps=True holds each value until the next point."""

    def __init__(self, ts: list[float], vs: list[float], steps: bool = False) -> None:
        self.ts, self.vs, self.steps = ts, vs, steps

    def value(self, t: float) -> float:
        ts, vs = self.ts, self.vs
        i = bisect.bisect_right(ts, t)
        if i == 0:
            return vs[0]
        if i == len(ts) or self.steps:
            return vs[i - 1]
        t0, t1 = ts[i - 1], ts[i]
        if t1 == t0:
            return vs[i]
        return vs[i - 1] + (vs[i] - vs[i - 1]) * (t - t0) / (t1 - t0)


class Pulses(Profile):
    def __init__(self, start_s: float, period_s: float, width_s: float, amplitude: float, count: int, base: float = 0.0) -> None:
        self.start, self.period, self.width, self.amp, self.count, self.base = start_s, period_s, width_s, amplitude, count, base

    def value(self, t: float) -> float:
        if t < self.start:
            return self.base
        n = math.floor((t - self.start) / self.period)
        if n >= self.count:
            return self.base
        return self.amp if (t - self.start - n * self.period) < self.width else self.base


def _number(v: Any, where: str, resolve: Callable[[Any], float] | None) -> float:
    if resolve is not None and isinstance(v, str):
        return resolve(v)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{where}: {v!r} is not a number")
    return float(v)


def _pairs(raw: Any, where: str, resolve) -> tuple[list[float], list[float]]:
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f"{where}: expected a non-empty list of [t, value] pairs")
    ts, vs = [], []
    for i, p in enumerate(raw):
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            raise ConfigError(f"{where}[{i}] = {p!r}: expected [t, value]")
        t = _number(p[0], f"{where}[{i}] time", None)
        if ts and t < ts[-1]:
            raise ConfigError(f"{where}[{i}]: time {t:g} s goes back (previous {ts[-1]:g} s)")
        ts.append(t)
        vs.append(_number(p[1], f"{where}[{i}] value", resolve))
    return ts, vs


def parse_profile(raw: Any, where: str, base_dir: Path | None = None, resolve: Callable[[Any], float] | None = None,
                  scale: float = 1.0) -> Profile:
    """A Profile from its scenario form; `scale` converts the written unit to SI (e.g. deg -> rad)."""
    if isinstance(raw, (int, float, str)) and not isinstance(raw, bool):
        return Constant(_number(raw, where, resolve) * scale)
    if not isinstance(raw, dict) or len(raw) != 1:
        raise ConfigError(f"{where}: expected a number or one of points, steps, pulses, csv; got {raw!r}")
    (kind, body), = raw.items()
    if kind in ("points", "steps"):
        ts, vs = _pairs(body, f"{where}.{kind}", resolve)
        return Points(ts, [v * scale for v in vs], steps=kind == "steps")
    if kind == "pulses":
        if not isinstance(body, dict):
            raise ConfigError(f"{where}.pulses: expected a mapping")
        known = {"start_s", "period_s", "width_s", "amplitude", "count", "base"}
        extra = set(body) - known
        if extra:
            raise ConfigError(f"{where}.pulses: unknown key {sorted(extra)[0]!r} (known: {', '.join(sorted(known))})")
        try:
            p = Pulses(float(body.get("start_s", 0.0)), float(body["period_s"]), float(body["width_s"]),
                       float(body["amplitude"]) * scale, int(body.get("count", 1)), float(body.get("base", 0.0)) * scale)
        except KeyError as e:
            raise ConfigError(f"{where}.pulses.{e.args[0]}: missing") from None
        if not 0 < p.width <= p.period:
            raise ConfigError(f"{where}.pulses: expected 0 < width_s <= period_s")
        return p
    if kind == "csv":
        path = Path(str(body))
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        if not path.is_file():
            raise ConfigError(f"{where}.csv: {path} does not exist")
        ts, vs = [], []
        with path.open(newline="") as fh:
            rows = csv.reader(fh)
            header = next(rows, None)
            if header is None or [h.strip() for h in header[:2]] != ["t", "value"]:
                raise ConfigError(f"{path}: expected a header row 't,value'")
            for n, row in enumerate(rows, start=2):
                try:
                    t, v = float(row[0]), float(row[1])
                except (ValueError, IndexError):
                    raise ConfigError(f"{path}: line {n}: expected two numbers t,value") from None
                if ts and t < ts[-1]:
                    raise ConfigError(f"{path}: line {n}: time {t:g} s goes back")
                ts.append(t)
                vs.append(v * scale)
        if not ts:
            raise ConfigError(f"{path}: no rows")
        return Points(ts, vs)
    raise ConfigError(f"{where}: unknown profile kind {kind!r} (use points, steps, pulses or csv)")
