"""`felfw esl flow-profile`: the time-optimal lift velocity for a given pump flow while ESL holds
the implement angle (thesis Fig. 4.3, felfw.safety.flow_profile). Added to the `esl` group."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Optional

import typer

from felfw.cli.common import ImplementOpt, JsonOpt, LoaderOpt, console, emit_json, load, table
from felfw.errors import UserError


def register(app: typer.Typer) -> None:
    for group in reversed(app.registered_groups):  # the latest: main() may register twice in one process
        if group.name == "esl":
            group.typer_instance.command("flow-profile")(flow_profile)
            group.typer_instance.command("flow-limit")(flow_limit)
            return
    esl = typer.Typer(help="Electronic self-levelling.", no_args_is_help=True)
    esl.command("flow-profile")(flow_profile)
    esl.command("flow-limit")(flow_limit)
    app.add_typer(esl, name="esl")


# ------------------------------------------------------------------------------ flow-limit campaign
FLOW_CASES = (("lower-low-rpm", "full"), ("rpm-step", "full"), ("rpm-step", "empty"))
FLOW_RECORD = ("u1", "u2", "joy_boom", "rpm", "gamma", "gamma_ref", "gamma_true", "esl_enable", "theta1_dot_true", "theta1_true",
               "theta2_true", "payload_kg", "flow_limited", "follow_capped")
FLOW_DURATION_S = 14.0
RPM_RELEASED = 2000.0


RELEASED_FOR_S = 0.5
RELEASE_WITHIN_S = 1.0  # issue 14: the limit released within 1 s of the rpm step
STROKE_END_DEG = 2.0


def release_s(t, rpm, limited, theta1=None, boom_low=None) -> float | None:
    """From the firmware's first sample of the raised rpm to the first tick from which `limited`
    (bool per tick) stays false for RELEASED_FOR_S (or to the end of the stroke, the boom within
    2 deg of its lower stop, where limiting is no longer the limiter's flow decision): how long
    the limit keeps holding the lever after the pump is back. None: no raised rpm, or never released.

    run_flow_limit asks it twice: on the pump's shortage flag (flow_limited: the issue's release,
    what the rpm gives back) and on the lever itself (|u1| < |joy_boom|: the follow cap too, the
    tilt valve's capacity, which no rpm raises)."""
    import numpy as np  # here, not at the top: `felfw --help` registers this command

    hi = np.flatnonzero(rpm >= RPM_RELEASED)
    if not hi.size:
        return None
    i0 = int(hi[0])
    limited = np.asarray(limited, dtype=bool).copy()
    if theta1 is not None and boom_low is not None:
        limited &= theta1 > boom_low + math.radians(STROKE_END_DEG)
    dt = float(t[1] - t[0])
    hold = max(1, int(round(RELEASED_FOR_S / dt)))
    for i in range(i0, len(t)):
        if not limited[i:i + hold].any():
            return round(float(t[i] - t[i0]), 3)
    return None


def lowering_rate_deg_s(tr) -> float:
    """Mean |theta1'| (deg/s, the plant's) while the driver's lever lowers: what any limit costs."""
    import numpy as np

    on = tr["joy_boom"] < -0.05
    return round(float(np.degrees(np.mean(np.abs(tr["theta1_dot_true"][on])))), 3) if on.any() else None


def firmware_plugins() -> dict[str, Any]:
    """The standard firmware's plugins (deploy/machines/firmware.yaml), beside the plant."""
    from felfw.config.loader import layer_path, read_yaml

    return read_yaml(layer_path("machines", "firmware"))["plugins"]


def run_flow_limit(loader: str, implement: str, cases=FLOW_CASES, *, machines: int | None = None, seed: int = 0,
                   jobs: int = 1, scheduler: str | None = None, on_result=None) -> dict[str, Any]:
    """The standard firmware (flow limiter on) on the flow-limitation cases, on machines 0..N:
    per run the steady ESL error while lowering (the driver's view, esl compare's metric) and,
    for the rpm step, the release time; the fleet's figures per case."""
    import numpy as np

    from felfw.cli.esl import _tool_free, esl_cell_metrics, fleet_summary
    from sim.batch import BatchJob, run_batch
    from sim.machine import draw

    cfg = load(loader, implement)
    plugins = firmware_plugins()
    fleet = list(range(machines + 1)) if machines else [None]
    batch = [BatchJob(loader, implement, sc, seed=seed, payload=pl, controllers=plugins, record=FLOW_RECORD, machine=m,
                      duration_s=FLOW_DURATION_S) for m in fleet for sc, pl in cases]
    result = run_batch(batch, processes=jobs, scheduler=scheduler, on_result=on_result)
    tool_free = _tool_free(cfg, None)
    from felfw.model import LoaderModel

    boom_low = LoaderModel.from_config(cfg).boom_range[0]
    cells = []
    for r in result.results:
        if r.error:
            continue
        j, tr = r.job, r.trace
        machine = draw(loader, implement, j.machine, cfg=cfg) if j.machine else None
        m = esl_cell_metrics(r.t, tr, tool_free, machine, r.calibration)
        steady = m["steady_lowering_deg"]
        rpm_step = j.scenario == "rpm-step"
        held = np.abs(tr["u1"]) < np.abs(tr["joy_boom"]) - 1e-9  # anything holds the lever back
        cells.append({"case": f"{j.scenario}/{j.payload}", "scenario": j.scenario, "payload": j.payload,
                      **({"machine": j.machine} if j.machine is not None else {}),
                      "steady_error_deg": steady, "peak_error_deg": m["peak_error_deg"],
                      "release_s": release_s(r.t, tr["rpm"], tr["flow_limited"] > 0.5, tr["theta1_true"], boom_low)
                      if rpm_step else None,
                      "lever_release_s": release_s(r.t, tr["rpm"], held, tr["theta1_true"], boom_low) if rpm_step else None,
                      "lowering_rate_deg_s": lowering_rate_deg_s(tr)})
    out = {"loader": loader, "implement": implement, "cells": cells,
           "batch": {"wall_s": round(result.wall_s, 2), "where": result.where},
           "runs": len(batch), "runs_done": len(result.results), "failed": [r.error for r in result.failed],
           "interrupted": result.interrupted}
    # a release that never came is no figure for the fleet's percentiles: listed here, with the late ones
    out["release_late"] = {case: [c.get("machine", 0) for c in cells if c["case"] == case
                                  and (c["release_s"] is None or c["release_s"] > RELEASE_WITHIN_S)]
                           for case in dict.fromkeys(c["case"] for c in cells if c["scenario"] == "rpm-step")}
    if machines:
        out["fleet"] = fleet_summary(cells, machines, "case", ("steady_error_deg", "peak_error_deg", "release_s",
                                                                 "lever_release_s", "lowering_rate_deg_s"))
    return out


def flow_limit(
    loader: str = LoaderOpt,
    implement: str = ImplementOpt,
    machines: Optional[int] = typer.Option(None, "--machines", help="run on machines 1..N of the fleet and on 0, the nominal one"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="a Dask scheduler (tcp://HOST:8786) to run on"),
    jobs: Optional[int] = typer.Option(None, "--jobs", "-j", min=1, max=64, help="worker processes; default 1, every core with --machines"),
    seed: int = typer.Option(0, "--seed", help="sensor noise seed"),
    as_json: bool = JsonOpt,
) -> None:
    """Flow limitation with the standard firmware: 800 rpm fast lowering with a full bucket and the
    800 -> 2000 rpm step; steady ESL error and release time, on the nominal machine or a fleet."""
    from felfw.cli.esl import check_fleet_options, finish_campaign
    from sim.batch import CampaignProgress, default_processes, require_dask

    check_fleet_options(machines, scheduler)
    if jobs is None:
        jobs = default_processes() if machines else 1
    if jobs > 1 or scheduler:
        require_dask("esl flow-limit --jobs/--machines/--scheduler")
    total = len(FLOW_CASES) * ((machines or 0) + 1)
    with CampaignProgress("esl flow-limit", total, enabled=not as_json) as bar:
        out = run_flow_limit(loader, implement, machines=machines, seed=seed, jobs=jobs, scheduler=scheduler, on_result=bar)

    def show() -> None:
        c = console()
        c.print(table(f"flow limitation {loader} + {implement}", ["case", "machine", "steady_error_deg", "peak_error_deg", "release_s"],
                      [[x["case"], x.get("machine"), x["steady_error_deg"], x["peak_error_deg"], x["release_s"]] for x in out["cells"]]))
        for case, figs in out.get("fleet", {}).get("by_case", {}).items():
            for fig, v in figs.items():
                if v.get("nominal") is not None or v.get("max") is not None:
                    c.print(f"{case} {fig}: nominal {v.get('nominal')}, p50 {v.get('p50')}, p95 {v.get('p95')}, "
                            f"max {v.get('max')} (machine {v.get('worst_machine')})")

    finish_campaign(out, as_json, show)


def profile_report(loader: str, implement: str, flow_lpm: float, gamma_deg: float, direction: str,
                   points: int = 200, rows: int = 25) -> tuple[dict[str, Any], Any]:
    """(the JSON object, the FlowProfile) for a machine of the config layers."""
    import numpy as np

    from felfw.control.lift_metering import LiftMetering
    from felfw.model import LoaderModel
    from felfw.safety.flow_profile import LPM, time_optimal_lift

    if not 0.0 < flow_lpm <= 1000.0:
        raise UserError(f"--flow-lpm {flow_lpm:g}: expected a pump flow in L/min, 0 < Q <= 1000")
    if direction not in ("lowering", "lifting"):
        raise UserError(f"--direction {direction!r}: expected lowering or lifting")
    cfg = load(loader, implement)
    h = cfg.hydraulics
    model = LoaderModel.from_config(cfg)
    q1_max = LiftMetering.from_config(cfg, model.lift).inflow(-1.0 if direction == "lowering" else 1.0)
    try:
        prof = time_optimal_lift(model, flow_lpm * LPM, lift_flow_max=q1_max,
                                 dead_zone=tuple(h.dead_zone_normalised_current), gamma=math.radians(gamma_deg),
                                 direction=direction, points=points)
    except ValueError as exc:
        raise UserError(f"felfw esl flow-profile: {exc}") from None
    idx = sorted({int(round(i)) for i in np.linspace(0, len(prof.x1) - 1, min(rows, len(prof.x1)))})
    speed = abs(prof.velocity)
    out = {
        "loader": cfg.loader.model, "implement": cfg.implement.name, "direction": direction,
        "flow_lpm": flow_lpm, "gamma_deg": gamma_deg,
        "pump_rpm_equivalent": round(flow_lpm * 1000.0 / h.pump_displacement_cm3_per_rev, 1),
        "lift_section_max_lpm": round(q1_max / LPM, 2),
        "levelable_theta1_deg": [round(math.degrees(float(a)), 2) for a in (prof.theta1.min(), prof.theta1.max())],
        "stroke_m": round(prof.stroke, 4),
        "lift_velocity_m_s": {"min": round(float(speed.min()), 5), "max": round(float(speed.max()), 5)},
        "travel_time_s": round(prof.travel_time, 3),
        "constant_velocity_time_s": round(prof.constant_time, 3),
        "time_saved_pct": round(100.0 * (1.0 - prof.travel_time / prof.constant_time), 2),
        "valve_limited_pct": round(100.0 * float(prof.valve_limited.mean()), 1),
        "points": [{
            "x1_m": round(float(prof.x1[i]), 4), "theta1_deg": round(math.degrees(float(prof.theta1[i])), 3),
            "theta2_deg": round(math.degrees(float(prof.theta2[i])), 3), "r_ref": round(float(prof.r_ref[i]), 5),
            "lift_velocity_m_s": round(float(prof.velocity[i]), 5),
            "theta1_dot_deg_s": round(math.degrees(float(prof.theta1_dot[i])), 4),
            "lift_flow_lpm": round(float(prof.lift_flow[i]) / LPM, 3), "tilt_flow_lpm": round(float(prof.tilt_flow[i]) / LPM, 3),
            "u1": round(float(prof.command[i]), 4), "valve_limited": bool(prof.valve_limited[i]),
        } for i in idx],
    }
    return out, prof


def plot_profile(prof, out: dict[str, Any], path: Path) -> Path:
    from felfw.plots import _save, plt  # the project's Agg backend and figure writer

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True)
    x = prof.x1 * 1000.0
    ax1.plot(x, abs(prof.velocity) * 1000.0, label="time-optimal |x1'|")
    ax1.axhline(prof.stroke / prof.constant_time * 1000.0, color="tab:gray", ls="--", label="constant, feasible everywhere")
    ax1.set_ylabel("lift cylinder velocity [mm/s]")
    ax1.set_title(f"{out['loader']} + {out['implement']}: {out['direction']} with ESL at {out['gamma_deg']:g} deg, "
                  f"{out['flow_lpm']:g} L/min")
    ax1.legend(loc="best")
    ax1.grid(True, alpha=0.3)
    ax2.plot(x, prof.command, color="tab:orange", label="boom command u1 (compensated lift)")
    ax2.plot(x, prof.r_ref, color="tab:green", label="r_ref (eq. 4.4)")
    ax2.set_ylabel("command u1, flow ratio r_ref [1]")
    ax2.set_xlabel("lift cylinder position x1 [mm]")
    ax2.legend(loc="best")
    ax2.grid(True, alpha=0.3)
    return _save(fig, path)


def flow_profile(
    loader: str = LoaderOpt,
    implement: str = ImplementOpt,
    flow_lpm: float = typer.Option(..., "--flow-lpm", help="pump flow available to the loader [L/min]"),
    gamma_deg: float = typer.Option(0.0, "--gamma-deg", help="implement angle ESL holds (tractor frame) [deg]"),
    direction: str = typer.Option("lowering", "--direction", help="lowering or lifting"),
    plot: Optional[Path] = typer.Option(None, "--plot", help="write the profile figure (PNG) here"),
    as_json: bool = JsonOpt,
) -> None:
    """Time-optimal lift cylinder velocity for a pump flow with self-levelling (thesis Fig. 4.3)."""
    out, prof = profile_report(loader, implement, flow_lpm, gamma_deg, direction)
    if plot is not None:
        out["plot"] = str(plot_profile(prof, out, plot))
    if as_json:
        emit_json(out)
        return
    c = console()
    c.print(f"{out['loader']} + {out['implement']}, {direction} at {flow_lpm:g} L/min (= {out['pump_rpm_equivalent']:g} rpm "
            f"of the pump), gamma {gamma_deg:g} deg: stroke {out['stroke_m']:.3f} m in {out['travel_time_s']:.2f} s "
            f"(constant velocity: {out['constant_velocity_time_s']:.2f} s, {out['time_saved_pct']:.1f} % saved)")
    c.print(table("profile", ["x1_m", "theta1_deg", "r_ref", "lift_velocity_m_s", "theta1_dot_deg_s", "u1"],
                  [[p["x1_m"], p["theta1_deg"], p["r_ref"], p["lift_velocity_m_s"], p["theta1_dot_deg_s"], p["u1"]]
                   for p in out["points"]]))
    if plot is not None:
        c.print(f"figure: {plot}")
