"""Speed of the simulator (called by `felfw bench`, recorded in docs/benchmarks.md).

realtime_factor(): one in-process sim-in-the-loop run (the full plant model, its sensors, and a
100 Hz controller in the real scheduler on the stepped clock): simulated seconds per wall second.
batch_factor(): the aggregate factor of a batch of 16 scenarios in a spawn pool.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from sim.batch import BatchJob, run_batch
from sim.runs import run_scenario, sim_config

BATCH_SCENARIOS = ("lift-slow", "lift-medium", "lift-fast", "lower-slow", "lower-medium", "lower-fast", "lower-pulsed",
                   "lower-low-rpm", "rpm-step", "work-cycle", "slope", "fault-theta1-stuck", "fault-p1a-offset",
                   "fault-theta2-dropout", "fault-pitch-delay", "fault-rpm-out-of-range")


def realtime_factor(loader: str = "RL-80", implement: str = "bucket-200", scenario: str = "work-cycle",
                    duration_s: float | None = None, controllers: dict[str, Any] | None = None, repeats: int = 3,
                    effects: str = "all") -> float:
    """Median over `repeats` runs of simulated s / wall s, hidden effects on (the full model)."""
    cfg = sim_config(loader, implement, scenario, effects=effects, controllers=controllers)
    factors = []
    for _ in range(repeats):
        r = run_scenario(cfg, duration_s)
        factors.append(r.report["sim_s"] / r.report["wall_s"])
    return statistics.median(factors)


def batch_factor(n: int = 16, processes: int | None = None, loader: str = "RL-80", implement: str = "bucket-200") -> dict[str, Any]:
    """Aggregate real-time factor of n scenarios run in parallel (wall time includes process start-up)."""
    names = [BATCH_SCENARIOS[i % len(BATCH_SCENARIOS)] for i in range(n)]
    jobs = [BatchJob(loader, implement, s, seed=i, effects="all") for i, s in enumerate(names)]
    result = run_batch(jobs, processes)
    summary = result.summary()
    return {k: summary[k] for k in ("jobs", "processes", "failed", "sim_s", "wall_s", "aggregate_realtime_factor")}


def report() -> dict[str, Any]:
    t0 = time.perf_counter()
    single = realtime_factor()
    return {
        "single_run": {"scenario": "work-cycle", "loader": "RL-80", "implement": "bucket-200", "controller": "core.manual @ 100 Hz",
                       "effects": "all", "realtime_factor": round(single, 1), "target": 50},
        "batch_16": batch_factor(16),
        "wall_s": round(time.perf_counter() - t0, 2),
    }
