"""Closed-loop runs of the ESL plugins on the simulator (felfw.runtime.run_stepped)."""

from __future__ import annotations

import math

import numpy as np

from felfw.cli.esl import controller_plugins
from felfw.control.esl_metrics import cell_metrics
from felfw.runtime import run_stepped
from sim.runs import sim_config
from sim.scenario import load_scenario

RECORD = ("gamma", "gamma_ref", "gamma_true", "u2", "joy_boom", "joy_tool", "esl_enable", "theta1_true", "theta1_dot_true")


def run(scenario: str, controller: str = "proposed", payload=None, loader="RL-80", implement="bucket-200",
        params: dict | None = None, plugins: dict | None = None, duration: float | None = None):
    """(RunResult, metrics) of one ESL run; error = true gamma - reference."""
    ctl = controller_plugins(controller, params=params)
    if plugins:
        ctl.update(plugins)
    cfg = sim_config(loader, implement, scenario, payload=payload, controllers=ctl)
    r = run_stepped(cfg, duration or load_scenario(scenario).duration_s, record=RECORD)
    tr = r.trace
    engaged = np.isfinite(tr["gamma_ref"]) & (tr["esl_enable"] > 0.5)
    return r, cell_metrics(r.t, tr["gamma_true"] - tr["gamma_ref"], tr["u2"], tr["joy_boom"], engaged,
                           boom_rate=tr["theta1_dot_true"])


def error_deg(r, t0: float, t1: float) -> np.ndarray:
    m = (r.t >= t0) & (r.t <= t1)
    return np.degrees(r.trace["gamma_true"][m] - r.trace["gamma_ref"][m])


def deg(v: float) -> float:
    return math.degrees(v)
