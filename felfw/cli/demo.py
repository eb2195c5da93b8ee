"""felfw demo: the reference machine (RL-80, bucket-200) sim-in-the-loop through a work cycle.

1. Calibrate the payload estimator on the simulated machine: lifts and lowerings with known
   loads (what a dealer does once per machine), written to the report folder.
2. Run the standard firmware (deploy/machines/firmware.yaml) with the plant in-process through
   the work-cycle scenario: fill, lift with ESL, dump, lower with ESL. Every signal is on the
   embedded Zenoh peer and logged to MCAP.
3. Print what was measured and write the report folder: the figure, summary.json, the log and
   the calibration. Every figure printed comes from this run.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import typer

from felfw.cli.common import JsonOpt, console, emit_json, progress, table
from felfw.errors import Interrupted, RunFailed, UserError

if TYPE_CHECKING:  # numpy only where a figure is computed: `felfw --help` registers this command
    import numpy as np

LOADER, IMPLEMENT, SCENARIO = "RL-80", "bucket-200", "work-cycle"
RECORD = ("theta1", "theta2", "theta1_true", "gamma", "gamma_ref", "gamma_true", "p1a", "p1b", "p2a", "p2b",
          "u1", "u2", "joy_boom", "esl_enable", "payload_est_kg", "payload_std_kg", "payload_valid", "payload_kg")


def calibrate_payload(out: Path, seed: int) -> Path:
    """The dealer's payload calibration on the simulated machine (sim.dealer.payload_runs: known-load
    lifts and lowerings at three speeds, ESL on) -> a payload calibration file."""
    from felfw.cli.common import load
    from felfw.estimation.calibration_file import write_calibration
    from felfw.estimation.offline import calibrate_dataset
    from felfw.estimation.regressors import PayloadRegressors
    from sim.dealer import payload_runs
    from sim.recorder import record_dataset

    ds = record_dataset(out / "calibration-data", LOADER, IMPLEMENT, payload_runs(), seed=seed + 100)
    terms = PayloadRegressors.from_config(load(LOADER, IMPLEMENT))
    path = out / "payload-calibration.yaml"
    write_calibration(path, calibrate_dataset(ds, terms))
    return path


def demo_config(calibration: Path, log: Path, seed: int, bus: bool, listen: str | None):
    from felfw.config import load_config

    overrides: dict[str, Any] = {
        "plugins": {
            "plant": {"params": {"scenario": SCENARIO, "seed": seed}},
            "payload": {"type": "payload.rls", "params": {"calibration_file": str(calibration)}},
            "log": {"type": "log.mcap", "params": {"path": str(log)}},
        },
        "bus": {"enabled": bus, **({"listen": [listen]} if listen else {})},
    }
    return load_config(LOADER, IMPLEMENT, files=["sim"], overrides=overrides)


def payload_figures(t: np.ndarray, tr: dict[str, np.ndarray], full_scale_kg: float) -> dict[str, Any]:
    """The trusted estimate at the end of each lift with a load, against the truth."""
    import numpy as np

    loaded = tr["payload_kg"] > 0
    valid = (tr["payload_valid"] > 0.5) & np.isfinite(tr["payload_est_kg"]) & loaded
    if not valid.any():
        return {"trusted": False, "reason": "no trusted estimate during the run"}
    i = int(np.flatnonzero(valid)[-1])
    est, truth = float(tr["payload_est_kg"][i]), float(tr["payload_kg"][i])
    return {"trusted": True, "t_s": round(float(t[i]), 2), "estimate_kg": round(est, 1),
            "std_kg": round(float(tr["payload_std_kg"][i]), 1), "truth_kg": round(truth, 1),
            "error_fs_pct": round(100.0 * abs(est - truth) / full_scale_kg, 3),
            "trusted_s": round(float(valid.sum()) * float(t[1] - t[0]), 2) if t.size > 1 else 0.0}


def esl_figures(t: np.ndarray, tr: dict[str, np.ndarray]) -> dict[str, Any]:
    """Tracking error of the true implement angle against the reference while ESL is engaged."""
    import numpy as np

    engaged = (tr["esl_enable"] > 0.5) & np.isfinite(tr["gamma_ref"])
    err = np.degrees(tr["gamma_true"] - tr["gamma_ref"])
    boom = np.degrees(np.gradient(tr["theta1_true"], t)) if t.size > 2 else np.zeros_like(t)
    held = engaged & (np.abs(tr["joy_boom"]) > 0.05)
    out = {}
    for name, sel in (("lifting", held & (boom > 0.5)), ("lowering", held & (boom < -0.5))):
        out[f"max_error_{name}_deg"] = round(float(np.max(np.abs(err[sel]))), 3) if sel.any() else None
        out[f"rms_error_{name}_deg"] = round(float(np.sqrt(np.mean(err[sel] ** 2))), 3) if sel.any() else None
    return out


REPORT_FILES = ("report.png", "summary.json", "run.mcap", "payload-calibration.yaml", "calibration-data")


def check_report_folder(out: Path, force: bool) -> None:
    """The report folder is replaced as a whole: refuse one that holds anything but a report."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: is a file; name a folder for the report")
    if Path.cwd().resolve().is_relative_to(out.resolve()):
        raise UserError(f"--out {out}: holds the current folder; name a folder of its own for the report")
    if out.is_dir() and not force:
        other = sorted(p.name for p in out.iterdir() if p.name not in REPORT_FILES)
        if other:
            raise UserError(f"--out {out}: holds files that are not a demo report ({', '.join(other[:3])}); "
                            "choose another folder or add --force to replace it")


def swap_in(tmp: Path, out: Path) -> None:
    """Put the finished report folder in place of the old one (which is kept until then)."""
    old = out.with_name(f".{out.name}.old-{os.getpid()}")
    if out.exists():
        out.rename(old)
    tmp.rename(out)
    shutil.rmtree(old, ignore_errors=True)


def register(app: typer.Typer) -> None:
    @app.command("demo")
    def demo_cmd(out: Path = typer.Option(Path("felfw-report"), "--out", "-o", help="report folder"),
                 seed: int = typer.Option(0, "--seed", help="simulator random seed"),
                 no_bus: bool = typer.Option(False, "--no-bus", help="don't publish on Zenoh"),
                 force: bool = typer.Option(False, "--force", help="replace an --out folder that holds other files (they are deleted)"),
                 json_out: bool = JsonOpt) -> None:
        """Run the reference machine through a scripted work cycle and write a report folder.
        The folder appears complete or not at all: Ctrl-C while calibrating leaves the old one as
        it was; Ctrl-C while running writes the report of the run so far (exit 130)."""
        check_report_folder(out, force)
        tmp = out.with_name(f".{out.name}.partial-{os.getpid()}")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        try:
            summary, failure = _demo(out, tmp, seed, no_bus, json_out)
            swap_in(tmp, out)
        except KeyboardInterrupt:
            raise Interrupted(f"interrupted before the report was written; {out}/ is as it was") from None
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        if json_out:
            emit_json(summary)
        else:
            _print(console(), summary)
        if summary["interrupted"]:
            raise Interrupted(f"interrupted after {summary['sim_s']:g} s of machine time; the report of the run "
                              f"so far is in {out}/")
        if failure:
            raise RunFailed(failure)


def _demo(out: Path, tmp: Path, seed: int, no_bus: bool, json_out: bool) -> tuple[dict[str, Any], str | None]:
    """Calibrate, run and write the report into tmp (it names the final paths under out)."""
    from felfw.bus.session import DEFAULT_ENDPOINT
    from felfw.cli import sigint
    from felfw.cli.run import quiet_live_faults, run_failure
    from felfw.logbook.reader import read_log
    from felfw.plots import log_report
    from felfw.runtime import run
    from sim.scenario import load_scenario

    con = console(stderr=json_out)
    t0 = time.perf_counter()
    con.print(f"felfw demo: {LOADER} + {IMPLEMENT}, scenario {SCENARIO}, report in {out}/")
    con.print("1/3 calibrating the payload estimator on simulated lifts and lowerings with known loads ...")
    calibration = calibrate_payload(tmp, seed)
    sigint.checkpoint()  # a Ctrl-C while calibrating that an import swallowed (Cython's init does)
    duration = load_scenario(SCENARIO).duration_s
    con.print(f"2/3 running the firmware sim-in-the-loop for {duration:g} s of machine time "
              f"({'bus on ' + DEFAULT_ENDPOINT if not no_bus else 'bus off'}; Ctrl-C stops it and reports) ...")
    log = tmp / "run.mcap"
    cfg = demo_config(calibration, log, seed, not no_bus, None)
    with quiet_live_faults(True), progress("simulating", enabled=not json_out) as bar:
        try:
            result = run(cfg, duration, record=RECORD, progress=bar, stop_on_sigint=True)
        except UserError as exc:
            if no_bus or "cannot listen" not in str(exc):
                raise
            con.print(f"   {DEFAULT_ENDPOINT} is taken ({exc}); using a free port instead")
            cfg = demo_config(calibration, log, seed, True, "tcp/127.0.0.1:0")
            result = run(cfg, duration, record=RECORD, progress=bar, stop_on_sigint=True)
    con.print("3/3 writing the report ...")
    rep, tr = result.report, result.trace
    failure = run_failure(cfg, rep)
    summary = {
        "loader": LOADER, "implement": IMPLEMENT, "scenario": SCENARIO, "seed": seed,
        "interrupted": rep["interrupted"], "failure": failure,
        "sim_s": rep["sim_s"], "wall_s": rep["wall_s"], "realtime_factor": rep["realtime_factor"],
        "ticks": rep["ticks"], "overruns": rep["overruns"], "tick_us": rep["tick_us"],
        "esl": {"controller": rep.get("esl", {}).get("controller"),
                "steady_error_deg": rep.get("esl", {}).get("steady_error_deg"), **esl_figures(result.t, tr)},
        "payload": {"full_scale_kg": cfg.full_scale_kg, **payload_figures(result.t, tr, cfg.full_scale_kg)},
        "faults": rep["faults"],
        "files": {name: str(out / f) for name, f in (("figure", "report.png"), ("log", "run.mcap"),
                                                       ("calibration", calibration.name), ("summary", "summary.json"))},
    }
    # the figure is `felfw plot run.mcap --report`: drawn from the log, so validity breaks the lines
    log_report(read_log([log]), tmp / "report.png", title=f"felfw demo: {LOADER} + {IMPLEMENT}, {SCENARIO}"
               + (" (interrupted)" if rep["interrupted"] else ""), full_scale_kg=cfg.full_scale_kg)
    summary["total_wall_s"] = round(time.perf_counter() - t0, 2)
    (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    return summary, failure


def _fmt(v: Optional[float], unit: str) -> str:
    return "n/a" if v is None else f"{v:g} {unit}"


def _print(con, s: dict[str, Any]) -> None:
    esl, pay = s["esl"], s["payload"]
    steady = esl.get("steady_error_deg") or {}
    rows = [
        ["machine time / wall time", f"{s['sim_s']:g} s / {s['wall_s']:.2f} s ({s['realtime_factor']}x real time)"],
        ["ticks, overruns", f"{s['ticks']}, {s['overruns']}"],
        ["tick time p50 / p99", f"{s['tick_us']['p50']:.0f} / {s['tick_us']['p99']:.0f} µs"],
        [f"ESL ({esl['controller']}) steady error, lifting", _fmt(steady.get("lifting"), "deg")],
        [f"ESL ({esl['controller']}) steady error, lowering", _fmt(steady.get("lowering"), "deg")],
        ["ESL max error while lifting / lowering",
         f"{_fmt(esl.get('max_error_lifting_deg'), 'deg')} / {_fmt(esl.get('max_error_lowering_deg'), 'deg')}"],
    ]
    if pay.get("trusted"):
        rows.append(["payload: estimate vs truth",
                     f"{pay['estimate_kg']:g} ± {pay['std_kg']:g} kg vs {pay['truth_kg']:g} kg "
                     f"({pay['error_fs_pct']:g} % of {pay['full_scale_kg']:g} kg FS)"])
    else:
        rows.append(["payload", pay.get("reason", "no estimate")])
    rows.append(["faults", str(len(s["faults"])) if s["faults"] else "none"])
    if s["interrupted"]:
        rows.insert(0, ["INTERRUPTED", f"by Ctrl-C after {s['sim_s']:g} s: the figures are of the run so far"])
    if s["failure"]:
        rows.insert(0, ["FAILED", s["failure"]])
    con.print(table("felfw demo: what this run measured", ["what", "value"], rows))
    for f in s["faults"][:10]:
        con.print(f"  fault {f['code']} from {f['plugin']} at t={f['t']:.2f} s: {f['message']}")
    con.print(f"report: {s['files']['figure']}, {s['files']['summary']}, log {s['files']['log']}")
