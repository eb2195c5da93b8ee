"""felfw payload: offline calibration and estimation of the payload over a data set."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer

from felfw.cli.common import ConfigOpt, JsonOpt, console, emit_json, table
from felfw.errors import DataError

MethodOpt = typer.Option("friction", "--method", "-M", help="paper-c | friction | moment | interpolation")
MotionOpt = typer.Option("auto", "--motion", help="auto (lifting if the run lifts, else lowering) | lift | lower")


def _terms(ds, config):
    from felfw.cli.common import load
    from felfw.estimation.regressors import PayloadRegressors

    return PayloadRegressors.from_config(load(ds.loader, ds.implement, config))


def calibration_for(ds, terms, calibration: Optional[Path]):
    """The given calibration file (checked against the data set), or one made from the data set's calibration runs."""
    from felfw.estimation.calibration_file import read_calibration
    from felfw.estimation.offline import calibrate_dataset

    if calibration is None:
        return calibrate_dataset(ds, terms)
    cal = read_calibration(calibration)
    if (cal.loader, cal.implement) != (ds.loader, ds.implement):
        raise DataError(f"{calibration}: calibrated for {cal.loader} + {cal.implement}, the data set is {ds.loader} + {ds.implement}")
    return cal


def estimate_report(ds, terms, cal, method: str, motion: str, include_calibration: bool = False) -> tuple[dict, list[str]]:
    """The `estimate --json` object and the problems (one line each) of runs without an estimate."""
    from felfw.estimation.offline import error_fs_pct, estimate_run

    runs = ds.runs if include_calibration else ds.test_runs
    out, problems = [], []
    for run in runs:
        est = estimate_run(run, terms, cal, method, motion)
        row = {"file": run.file, "estimate_kg": _r(est.estimate_kg), "std_kg": _r(est.std_kg)}
        if run.payload_kg is not None and est.estimate_kg is not None:
            row["error_fs_pct"] = round(error_fs_pct(est.estimate_kg, run.payload_kg, terms.full_scale_kg), 3)
        if est.problem:
            problems.append(f"{run.file}: {est.problem}")
        out.append(row)
    return {"full_scale_kg": terms.full_scale_kg, "method": method, "runs": out}, problems


def _r(x):
    return None if x is None else round(float(x), 2)


def register(app: typer.Typer) -> None:
    sub = typer.Typer(help="Payload estimation: calibrate on known loads, estimate, compare methods.", no_args_is_help=True)

    @sub.command("calibrate")
    def calibrate_cmd(
        dataset: Path = typer.Argument(..., help="data set folder (dataset.json + CSV runs)"),
        output: Path = typer.Option(..., "--output", "-o", help="calibration file to write (YAML)"),
        config: Optional[list[Path]] = ConfigOpt,
        json_out: bool = JsonOpt,
    ) -> None:
        """Calibrate every method on the data set's calibration runs only."""
        from felfw.dataset import read_dataset
        from felfw.estimation.calibration_file import write_calibration
        from felfw.estimation.offline import calibrate_dataset

        ds = read_dataset(dataset)
        terms = _terms(ds, config)
        cal = calibrate_dataset(ds, terms)
        write_calibration(output, cal)
        summary = {
            "output": str(output),
            "loader": ds.loader,
            "implement": ds.implement,
            "calibration_runs": cal.runs,
            "methods": {k: {"rms_residual_Nm": round(v.rms_residual_Nm, 1), "n_samples": v.n_samples} for k, v in cal.methods.items()},
            "interpolation": cal.baseline is not None,
            "notes": cal.notes,
        }
        if json_out:
            emit_json(summary)
            return
        con = console()
        rows = [[k, v["rms_residual_Nm"], v["n_samples"]] for k, v in summary["methods"].items()]
        con.print(table(f"payload calibration of {ds.loader} + {ds.implement} -> {output}", ["name", "rms residual N m", "samples"], rows))
        for n in cal.notes:
            con.print(f"note: {n}")

    @sub.command("estimate")
    def estimate_cmd(
        dataset: Path = typer.Argument(..., help="data set folder"),
        calibration: Optional[Path] = typer.Option(None, "--calibration", help="from `felfw payload calibrate`; default: calibrate on the data set's calibration runs"),
        method: str = MethodOpt,
        motion: str = MotionOpt,
        all_runs: bool = typer.Option(False, "--all", help="estimate the calibration runs too"),
        config: Optional[list[Path]] = ConfigOpt,
        json_out: bool = JsonOpt,
    ) -> None:
        """Estimate each test run's payload (error in % FS where the manifest gives the truth)."""
        from felfw.dataset import read_dataset
        from felfw.estimation.offline import ALL_METHODS, MOTIONS

        if method not in ALL_METHODS:
            raise DataError(f"--method {method}: expected one of {', '.join(ALL_METHODS)}")
        if motion not in MOTIONS:
            raise DataError(f"--motion {motion}: expected one of {', '.join(MOTIONS)}")
        ds = read_dataset(dataset)
        terms = _terms(ds, config)
        cal = calibration_for(ds, terms, calibration)
        report, problems = estimate_report(ds, terms, cal, method, motion, all_runs)
        for p in problems:
            print(f"felfw: {p}", file=sys.stderr)
        if json_out:
            emit_json(report)
            return
        rows = [[r["file"], r["estimate_kg"], r["std_kg"], r.get("error_fs_pct")] for r in report["runs"]]
        console().print(table(f"payload, method {method} (FS {terms.full_scale_kg:g} kg)", ["name", "estimate kg", "std kg", "error % FS"], rows))

    @sub.command("compare")
    def compare_cmd(
        dataset: Path = typer.Argument(..., help="data set folder"),
        calibration: Optional[Path] = typer.Option(None, "--calibration", help="calibration file; default: the data set's own calibration runs"),
        motion: str = MotionOpt,
        config: Optional[list[Path]] = ConfigOpt,
        json_out: bool = JsonOpt,
    ) -> None:
        """Every method side by side on the same test runs: max and RMS error in % FS."""
        from felfw.dataset import read_dataset
        from felfw.estimation.offline import ALL_METHODS, summarise

        ds = read_dataset(dataset)
        terms = _terms(ds, config)
        cal = calibration_for(ds, terms, calibration)
        out = {"full_scale_kg": terms.full_scale_kg, "loader": ds.loader, "implement": ds.implement, "methods": {}}
        for method in ALL_METHODS:
            rep, problems = estimate_report(ds, terms, cal, method, motion)
            errs = [r.get("error_fs_pct") for r in rep["runs"]]
            out["methods"][method] = {**summarise(errs), "no_estimate": len(problems)}
        if json_out:
            emit_json(out)
            return
        rows = [[m, v.get("max_error_fs_pct"), v.get("rms_error_fs_pct"), v.get("n"), v["no_estimate"]] for m, v in out["methods"].items()]
        console().print(table(f"payload methods on {ds.loader} + {ds.implement} (FS {terms.full_scale_kg:g} kg)",
                              ["name", "max % FS", "rms % FS", "runs", "no estimate"], rows))

    app.add_typer(sub, name="payload")
