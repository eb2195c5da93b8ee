"""Batch mode: many scenarios or parameter sweeps in parallel processes (multiprocessing spawn:
each worker is a fresh interpreter, safe next to Zenoh), for campaigns.

    jobs = [BatchJob("RL-80", "bucket-200", s, seed=i) for i, s in enumerate(names)]
    result = run_batch(jobs, processes=2)
    result.aggregate_factor   # simulated seconds of all jobs per wall second of the batch
"""

from __future__ import annotations

import multiprocessing
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class BatchJob:
    loader: str
    implement: str
    scenario: str
    seed: int = 0
    payload: Any = None
    effects: str = "scenario"
    duration_s: float | None = None
    plant: dict[str, Any] | None = None
    controllers: dict[str, Any] | None = None  # plugins beside the plant; default core.manual
    record: tuple[str, ...] = ()  # signals to return as traces


@dataclass
class JobResult:
    job: BatchJob
    report: dict[str, Any]
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trace: dict[str, np.ndarray] = field(default_factory=dict)
    error: str | None = None


@dataclass
class BatchResult:
    results: list[JobResult]
    wall_s: float
    processes: int

    @property
    def sim_s(self) -> float:
        return float(sum(r.report.get("sim_s", 0.0) for r in self.results))

    @property
    def aggregate_factor(self) -> float:
        """Simulated seconds of the whole batch per wall second."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("nan")

    def summary(self) -> dict[str, Any]:
        return {
            "jobs": len(self.results),
            "processes": self.processes,
            "failed": sum(r.error is not None for r in self.results),
            "sim_s": round(self.sim_s, 3),
            "wall_s": round(self.wall_s, 3),
            "aggregate_realtime_factor": round(self.aggregate_factor, 2),
            "per_job": [
                {"scenario": r.job.scenario, "loader": r.job.loader, "implement": r.job.implement, "seed": r.job.seed,
                 "realtime_factor": r.report.get("realtime_factor"), "faults": len(r.report.get("faults", [])),
                 **({"error": r.error} if r.error else {})}
                for r in self.results
            ],
        }


def run_job(job: BatchJob) -> JobResult:
    """One job in this process (what each worker runs). A user error is reported, not raised."""
    from felfw.errors import UserError
    from sim.runs import run_scenario, sim_config

    try:
        cfg = sim_config(job.loader, job.implement, job.scenario, seed=job.seed, payload=job.payload, effects=job.effects,
                         plant=job.plant, controllers=job.controllers)
        r = run_scenario(cfg, job.duration_s, record=job.record)
        return JobResult(job, r.report, r.t, r.trace)
    except UserError as exc:
        return JobResult(job, {}, error=str(exc))


def run_batch(jobs: list[BatchJob], processes: int | None = None) -> BatchResult:
    """Run the jobs in a spawn pool of `processes` workers (default: the CPUs this process may use)."""
    if processes is None:
        processes = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    processes = max(1, min(processes, len(jobs) or 1))
    t0 = time.perf_counter()
    if processes == 1:
        results = [run_job(j) for j in jobs]
    else:
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(processes) as pool:
            results = pool.map(run_job, jobs, chunksize=1)
    return BatchResult(results, time.perf_counter() - t0, processes)
