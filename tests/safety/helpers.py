"""The standard firmware on the in-process simulator (the `sim` layer, as `felfw run --sim`),
with every signal's value and valid flag recorded per tick."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from felfw.config import load_config
from felfw.runtime import RunResult, run
from sim.scenario import SCENARIO_DIR

DEG = math.pi / 180.0


def firmware(scenario: str | Path, *, payload: Any = None, seed: int = 0, loader: str = "RL-80",
             implement: str = "bucket-200", calibration: Path | None = None, flow: dict | None = None,
             plugins: dict | None = None):
    """The standard firmware (deploy/machines/firmware.yaml via the sim layer) on a scenario;
    with `calibration` also the payload estimator; `flow` sets flow_limit params."""
    plant: dict[str, Any] = {"scenario": str(scenario), "seed": seed}
    if payload is not None:
        plant["payload"] = payload
    p: dict[str, Any] = {"plant": {"params": plant}}
    if calibration is not None:
        p["payload"] = {"type": "payload.rls", "params": {"calibration_file": str(calibration)}}
    if flow:
        p["flow_limit"] = {"params": flow}
    p.update(plugins or {})
    return load_config(loader, implement, files=["sim"], overrides={"bus": {"enabled": False}, "plugins": p})


class Recorded:
    """Per-tick values and valid flags of chosen signals (index k = tick k)."""

    def __init__(self, result: RunResult, t: np.ndarray, values: dict[str, np.ndarray], valid: dict[str, np.ndarray]):
        self.result, self.t, self.values, self.valid = result, t, values, valid

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[name]

    @property
    def faults(self) -> list[dict]:
        return self.result.faults

    def first(self, code: str) -> int | None:
        """The tick of the first raise of a fault code, None if never."""
        ticks = [f["tick"] for f in self.result.faults if f["code"] == code]
        return min(ticks) if ticks else None


def run_recorded(cfg, duration_s: float, names: list[str], options: dict | None = None) -> Recorded:
    store: dict[str, Any] = {}

    def started(sched) -> None:
        sigs = [sched.signals[n] for n in names]
        n = int(round(duration_s * sched.rate_hz))
        vals, ok, t = np.full((len(names), n), np.nan), np.zeros((len(names), n), dtype=bool), np.full(n, np.nan)

        def after(k: int, tk: float) -> None:
            if k < n:
                t[k] = tk
                for j, s in enumerate(sigs):
                    vals[j, k] = s.value
                    ok[j, k] = s.valid

        sched.after_tick.append(after)
        store.update(vals=vals, ok=ok, t=t)

    result = run(cfg, duration_s, bus=False, options=options, on_started=started)
    return Recorded(result, store["t"], {n: store["vals"][j] for j, n in enumerate(names)},
                    {n: store["ok"][j] for j, n in enumerate(names)})


def scenario_file(folder: Path, name: str, base: str, **changes: Any) -> Path:
    """A library scenario with top-level keys replaced (e.g. sensors=..., ground=...), as a file."""
    data = yaml.safe_load((SCENARIO_DIR / f"{base}.yaml").read_text())
    data.update(changes)
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path
