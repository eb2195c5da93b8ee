"""felfw identify: the declared model's residual on measured data, the effect behind it, the
augmented model, and the payload error before and after (felfw.identify)."""

from __future__ import annotations

import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Optional

import typer

from felfw.cli.common import ConfigOpt, JsonOpt, check_output, console, emit_json, table
from felfw.errors import DataError, UserError
from felfw.estimation.methods import IDENTIFIED


def one_blas_thread() -> None:
    """Identification works on small matrices (~230 columns): OpenBLAS's threads gain nothing
    there and spin against every other user of a shared machine (the nested check's 14-run
    discovery set: wall 31.8 s with its threads at load 12, 13.4 s with one; docs/identify.md
    "Timing"). Only before numpy is loaded, and never over the user's own setting."""
    import os
    import sys

    if "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def load_input(paths: list[Path], tests: list[Path], loader: Optional[str], implement: Optional[str]):
    """A data set folder (or its dataset.json), or MCAP logs: each log one run, calibration for
    the positional logs (their known payload from the log's constant payload_kg truth), test
    for those given with --test (their truth, if any, only scores)."""
    from felfw.dataset import read_dataset

    logs = [p for p in paths if p.suffix == ".mcap"]
    if not logs:
        if len(paths) != 1 or tests:
            raise UserError("give one data set folder (or its dataset.json), or MCAP logs (--test only with logs)")
        return read_dataset(paths[0])
    if len(logs) != len(paths):
        raise UserError("give either one data set folder or MCAP logs, not both")
    bad = [p for p in tests if p.suffix != ".mcap"]
    if bad:
        raise UserError(f"--test {bad[0]}: expected an MCAP log (.mcap)")
    from felfw.logbook.export import export_dataset

    with tempfile.TemporaryDirectory(prefix="felfw-identify-") as tmp:
        for role, group in (("calibration", logs), ("test", tests)):
            for log in group:  # one at a time, so that an error names its log
                try:
                    export_dataset([[str(log)]], tmp, loader, implement, role)
                except DataError as exc:
                    msg = str(exc)
                    if "needs its known payload_kg" in msg:
                        msg = ("a calibration log needs its known payload: it holds no constant payload_kg; export it "
                               "with `felfw log export --role calibration --payload-kg KG` and identify the data set")
                    raise DataError(f"{log}: {msg.replace(tmp, 'the logs')}") from None
        ds = read_dataset(tmp)
    return replace(ds, root=logs[0].parent)


def firmware_model(cfg, loader: str, implement: str, declared: str | None = None):
    """The payload model the machine config runs: its payload.rls plugin's method and
    calibration file (felfw.identify.pipeline.FirmwareModel). declared: --model, which an
    identified model in the config needs (it cannot be the baseline of a new identification)."""
    from felfw.estimation.calibration_file import read_calibration
    from felfw.identify.pipeline import FIRMWARE_DEFAULT_METHOD, FirmwareModel

    name, spec = next(((n, p) for n, p in cfg.plugins.items() if p.type == "payload.rls"), (None, None))
    if spec is None:
        return FirmwareModel()
    from plugins.payload import PayloadRls

    method = str(spec.params.get("method", PayloadRls.Params.model_fields["method"].default))  # the plugin's own default
    source = f"plugins.{name} (payload.rls) of the machine config"
    if method == IDENTIFIED:
        if declared:
            return FirmwareModel(FIRMWARE_DEFAULT_METHOD, None, f"{source}: an identified model; --model {declared} declared")
        raise DataError(f"plugins.{name}.params.method = identified: the machine runs an identified model already; "
                        f"identify against a declared one with --model (e.g. --model {FIRMWARE_DEFAULT_METHOD})")
    path = spec.params.get("calibration_file")
    if not path:
        return FirmwareModel(method, None, source)
    where = f"plugins.{name}.params.calibration_file"
    try:
        calset = read_calibration(path)
    except DataError as exc:
        raise DataError(f"{where}: {exc}") from None
    if (calset.loader, calset.implement) != (loader, implement):
        raise DataError(f"{where}: {path} is calibrated for {calset.loader} + {calset.implement}, the data set is {loader} + {implement}")
    if method not in calset.methods:
        raise DataError(f"{where}: {path} holds no calibration of method {method}")
    return FirmwareModel(method, calset, source, str(path))


def input_files(paths: list[Path]) -> list[Path]:
    """The files an identification reads: each data set's manifest and CSV runs, each log."""
    out = []
    for p in paths:
        out += [p / "dataset.json", *p.glob("*.csv")] if p.is_dir() else [p]
    return out


def write_report(ident, out: Path, report: dict) -> list[Path]:
    """The report folder: identify.json, report.md and the figures."""
    import matplotlib.pyplot as plt

    from felfw.identify.figures import report_figures

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--report {out}: cannot create the folder: {exc.strerror or exc}") from None
    written = []
    try:
        (out / "identify.json").write_text(json.dumps(report, indent=1, allow_nan=False) + "\n")
        written.append(out / "identify.json")
        (out / "report.md").write_text(markdown(report))
        written.append(out / "report.md")
        for name, fig in report_figures(ident).items():
            fig.tight_layout()
            fig.savefig(out / name, dpi=110)
            plt.close(fig)
            written.append(out / name)
    except OSError as exc:
        raise UserError(f"--report {out}: cannot write: {exc.strerror or exc}") from None
    return written


def markdown(r: dict) -> str:
    """The report's text: before and after, the ranking, the parameters, the notes."""
    b, a = r["baseline"], r["after"]
    lines = [f"# felfw identify: {r['loader']} + {r['implement']} (FS {r['full_scale_kg']:g} kg)", "",
             f"**Verdict: {r['verdict']}.** Before: {b['weighing']}.", "",
             "| | model | residual RMS [N m] (1 s windows) | noise floor [N m] | ratio | held-out ratio | test runs | max error [% FS] "
             "| RMS error [% FS] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for label, m in (("before", b), ("after", a)):
        lines.append(f"| {label} | `{m['model']}` | {m['residual_rms_Nm']} | {m['floor_rms_Nm']} | {m['floor_ratio']} "
                     f"| {m['held_out']['ratio']} ({m['held_out']['runs_predicted']} runs) "
                     f"| {m.get('test_runs_scored', 0)} | {m.get('max_error_fs_pct', '')} | {m.get('rms_error_fs_pct', '')} |")
    u = r.get("unexplained")
    if u:
        lines += ["", f"Unexplained: the residual ({u['residual_rms_Nm']} N m) is {u['ratio']} x the noise floor "
                  f"({u['floor_rms_Nm']} N m); it follows {', '.join(u['follows']) or 'no single signal'}."]
    for o in r["out_of_bounds"]:
        v = o["violations"][0]
        lines += ["", f"Not added, out of bounds: {o['name']} ({o['family']}): {v['parameter']} = {v['value']} +- {v['std']}, "
                  f"{v['by']} outside {v['bound']} ({v['why']})."]
    for h in r["held"]:
        lines += ["", f"Held at zero ({h['family']}): {', '.join(h['held_at_zero'])}: {h['why']}."]
    lines += ["", f"Found on all calibration runs: {', '.join(r['found']) or 'nothing'}. Deployed: "
              f"{', '.join(r['selected']) or 'nothing (the baseline)'} ({r['deployed_why']})."]
    nested = r.get("nested")
    if nested:
        o = nested["overall"]
        lines += ["", f"## The choice, each calibration run held out ({nested['folds']} folds)", "",
                  f"Held-out torque RMS {o['held_out_rms_baseline_Nm']} -> {o['held_out_rms_selected_Nm']} N m, blind weighing RMS "
                  f"{o['weighing_rms_baseline_kg']} -> {o['weighing_rms_selected_kg']} kg (the baseline -> each fold's own choice).", "",
                  "| effect | folds chosen | held-out SSE without -> with [N m^2] | noise share | weighing RMS without -> with [kg] | deployed | why |",
                  "|---|---|---|---|---|---|---|"]
        for e in nested["effects"]:
            lines.append(f"| {e['effect']} | {e['folds_chosen']}/{e['folds']} | {e['held_out_sse_without_Nm2']} -> {e['held_out_sse_with_Nm2']} "
                         f"| {e['noise_share_Nm2']} | {e['weighing_rms_without_kg']} -> {e['weighing_rms_with_kg']} "
                         f"| {'yes' if e['deployed'] else 'no'} | {e['why']} |")
    lines += ["", f"Selected: {', '.join(r['selected']) or 'nothing'}", "",
              "## Candidates against the declared model", "",
              "| rank | family | score (partial F) | ERR | p (HAC F-test) | held-out (median over runs) | condition | selected | not distinguishable from |",
              "|---|---|---|---|---|---|---|---|---|"]
    for i, c in enumerate(r["candidates"], 1):
        lines.append(f"| {i} | {c['family']} | {c['score']} | {c['err']} | {c['p_value']} | {c['cv']} | {c['condition_number']} "
                     f"| {'yes' if c['selected'] else ''} | {', '.join(c['not_distinguishable_from'])} |")
    if r["not_offered"]:
        lines += ["", "Not offered: " + "; ".join(f"{k} ({v})" for k, v in r["not_offered"].items())]
    lines += ["", "## Steps", ""] + [f"- {s['stage']}: {s['chosen'] or (('removed ' + s['removed']) if s['removed'] else 'stop')}: "
                                     f"{s['reason']}" for s in r["steps"]]
    lines += ["", "## Parameters after (value +- std, SI units)", ""]
    lines += [f"- {p['name']}: {p['value']:.6g} +- {p['std']:.3g}" for p in a["parameters"]]
    lines += ["", "## Runs", "", "| file | role | truth [kg] | before [kg] | after [kg] | error before [% FS] | error after [% FS] |",
              "|---|---|---|---|---|---|---|"]
    for run in r["runs"]:
        lines.append(f"| {run['file']} | {run['role']} | {run.get('truth_kg', '')} | {run['estimate_before_kg']} | "
                     f"{run['estimate_after_kg']} | {run.get('error_before_fs_pct', '')} | {run.get('error_after_fs_pct', '')} |")
    if r["notes"]:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in r["notes"]]
    return "\n".join(lines) + "\n"


def identify_cmd(
    dataset: Optional[list[Path]] = typer.Argument(None, help="data set folder (dataset.json + CSV runs), or MCAP log(s) of "
                                                   "calibration runs (none with --sil)"),
    model: Optional[str] = typer.Option(None, "--model", "-M", help="declared model: METHOD[-family][+family] (with --sil: the firmware's METHOD; METHOD: paper-c, "
                                        "friction, moment); default: the machine config's payload.rls method, else friction; with --sil payload.rls's default, moment)"),
    output: Optional[Path] = typer.Option(None, "--output", "-o", help="write the augmented model as a calibration file (YAML) "
                                          "for `felfw payload estimate --calibration`"),
    deploy: Optional[Path] = typer.Option(None, "--deploy", help="with -o: also write a machine config layer (YAML, for -c) "
                                          "that runs the model in payload.rls and has the drivers apply its sensor "
                                          "corrections (angle, pressure, delay); -o then leaves those to the drivers"),
    report: Optional[Path] = typer.Option(None, "--report", help="folder for identify.json, report.md and the residual figures"),
    discover: bool = typer.Option(True, "--discover/--no-discover", help="propose terms of the generic dictionary when the "
                                  "library leaves structure above the noise floor"),
    test: list[Path] = typer.Option([], "--test", help="with MCAP input: a log of a test run (truth only scores)"),
    loader: Optional[str] = typer.Option(None, "--loader", "-l", help="with MCAP input: the loader, if the log does not name it"),
    implement: Optional[str] = typer.Option(None, "--implement", "-i", help="with MCAP input: the implement, if the log does not name it"),
    sil: bool = typer.Option(False, "--sil", help="the whole loop on a simulated machine: the firmware weighs, its runs are "
                             "identified, the model deployed, the firmware weighs again (-o/--report: the folder)"),
    machine: Optional[int] = typer.Option(None, "--machine", min=0, help="with --sil: machine K of the simulated fleet (sim.machine)"),
    effects: Optional[str] = typer.Option(None, "--effects", help="with --sil: the hidden sensor effect (felfw.identify.sil.EFFECTS; "
                                          "default pressure-gain, none with --machine)"),
    seed: int = typer.Option(0, "--seed", help="with --sil: the simulator's first seed"),
    config: Optional[list[Path]] = ConfigOpt,
    json_out: bool = JsonOpt,
) -> None:
    """Fit the declared model on the calibration runs, trace its residual to the effect it
    lacks, add what the data support, and weigh every run before and after."""
    one_blas_thread()
    if sil:
        if dataset or test or config:
            raise UserError("--sil simulates its own runs and firmware: give no data set, --test or -c")
        if deploy is not None:
            raise UserError("--deploy is for a data set; --sil writes its own deploy.yaml")
        return sil_cmd(output or report, machine, effects, seed, loader, implement, discover, json_out, model)
    if not dataset:
        raise UserError("give a data set folder (or its dataset.json) or MCAP logs, or --sil")
    if machine is not None or effects is not None:
        raise UserError("--machine and --effects belong to --sil")
    from felfw.cli.common import load
    from felfw.estimation.regressors import PayloadRegressors
    from felfw.identify.library import Limits
    from felfw.identify.pipeline import identify

    t0 = time.perf_counter()
    if deploy is not None and output is None:
        raise UserError("--deploy needs -o MODEL.yaml: the layer points payload.rls at that model file")
    if output is not None:
        check_output(output, inputs=input_files([*dataset, *test]), option="-o")
    if deploy is not None:
        check_output(deploy, inputs=input_files([*dataset, *test, output]), option="--deploy")
        if deploy.resolve() == output.resolve():
            raise UserError(f"--deploy {deploy}: is the -o model file; name another file")
    ds = load_input(dataset, test, loader, implement)
    cfg = load(ds.loader, ds.implement, config)
    terms = PayloadRegressors.from_config(cfg)
    ident = identify(ds, terms, model, firmware_model(cfg, ds.loader, ds.implement, model), Limits.from_config(cfg), discover=discover)
    out = ident.as_dict()
    out["identification_s"] = round(time.perf_counter() - t0, 2)
    if output is not None:
        from felfw.estimation.identified_file import write_model

        doc = ident.model_document(str(dataset[0]))
        layer: dict = {}
        left: dict = {}  # corrections the calibration section has no key for: the model file applies them
        if deploy is not None and ident.deployed["deployed"]:
            from felfw.identify.sil import through_layer

            # on top of the calibration the runs were logged through (the machine config's); the
            # model file leaves what the layer holds to the drivers
            layer, left, doc = through_layer(doc, cfg.calibration.model_dump(), str(deploy))
        try:
            out["output"] = str(write_model(output, doc))
        except OSError as exc:
            raise UserError(f"-o {output}: cannot write: {exc.strerror or exc}") from None
        if deploy is not None:
            out["deploy"] = _write_deploy(deploy, output, layer, left) if ident.deployed["deployed"] else None
            if out["deploy"] is None:
                out["notes"].append(f"--deploy {deploy} not written: {ident.deployed['why']}; the firmware keeps its own model")
    if report is not None:
        out["report"] = [str(p) for p in write_report(ident, report, out)]
    out["elapsed_s"] = round(time.perf_counter() - t0, 2)  # everything but the imports
    if json_out:
        emit_json(out)
        return
    con = console()
    b, a = out["baseline"], out["after"]
    typer.echo(f"before: {b['model']}")  # model names are long: whole lines, not table cells
    typer.echo(f"after:  {a['model']}")
    typer.echo(f"verdict: {out['verdict']}")
    typer.echo(f"found: {', '.join(out['found']) or 'nothing'}; deployed: {'yes' if out['deployed'] else 'no'} ({out['deployed_why']})")
    con.print(table(f"felfw identify {ds.loader} + {ds.implement} (FS {out['full_scale_kg']:g} kg)",
                    ["name", "residual RMS N m", "max error % FS", "rms error % FS"],
                    [["before", b["residual_rms_Nm"], b.get("max_error_fs_pct"), b.get("rms_error_fs_pct")],
                     ["after", a["residual_rms_Nm"], a.get("max_error_fs_pct"), a.get("rms_error_fs_pct")]]))
    con.print(table("candidates (ranked against the declared model)", ["name", "score", "err", "p", "cv", "selected"],
                    [[c["family"], c["score"], c["err"], c["p_value"], c["cv"], "yes" if c["selected"] else ""] for c in out["candidates"]]))
    for s in out["steps"]:
        con.print(f"{s['chosen'] or 'stop'}: {s['reason']}")
    for n in out["notes"]:
        con.print(f"note: {n}")
    if output is not None:
        con.print(f"model: {output}")
    if out.get("deploy"):
        con.print(f"machine config layer: {out['deploy']['file']} (use with -c)")
    if report is not None:
        con.print(f"report: {report}")


def _write_deploy(path: Path, model_file: Path, layer: dict, left: dict) -> dict:
    import yaml

    from felfw.estimation.methods import IDENTIFIED
    from felfw.identify.sil import machine_layer

    try:
        path.write_text(yaml.safe_dump(machine_layer(IDENTIFIED, model_file.resolve(), layer), sort_keys=False))
    except OSError as exc:
        raise UserError(f"--deploy {path}: cannot write: {exc.strerror or exc}") from None
    return {"file": str(path), "calibration": layer, "left_to_the_model": left}


SIL_FILES = ("sil.json", "model.yaml", "deploy.yaml", "payload-calibration.yaml")


def sil_cmd(folder: Optional[Path], machine: Optional[int], effects: Optional[str], seed: int, loader: Optional[str],
            implement: Optional[str], discover: bool, json_out: bool, model: Optional[str] = None) -> None:
    """felfw identify --sil (felfw.identify.sil): before, identify, deploy, after."""
    from felfw.identify.sil import DEFAULT_EFFECT, SilPlan, check_effect, check_method, run_sil

    folder = Path(folder or "identify-sil")
    if folder.exists() and not folder.is_dir():
        raise UserError(f"-o {folder}: is a file; name a folder for the SIL demonstration")
    for name in SIL_FILES:
        check_output(folder / name, option="-o")
    effect = check_effect(effects or ("none" if machine else DEFAULT_EFFECT))
    if not machine and effect == "none":
        raise UserError("--effects none on the nominal machine: nothing is hidden; name an effect or a fleet machine (--machine K >= 1)")
    plan = SilPlan(loader=loader or "RL-80", implement=implement or "bucket-200", effect=effect, machine=machine, seed=seed,
                   discover=discover, **({"method": check_method(model)} if model else {}))
    t0 = time.perf_counter()
    say = (lambda msg: None) if json_out else (lambda msg: typer.echo(f"... {msg}", err=True))
    out = run_sil(plan, folder, say)
    out["elapsed_s"] = round(time.perf_counter() - t0, 1)
    out["files"]["report"] = str(folder / "sil.json")
    try:
        (folder / "sil.json").write_text(json.dumps(out, indent=1, allow_nan=False) + "\n")
    except OSError as exc:
        raise UserError(f"-o {folder}: cannot write: {exc.strerror or exc}") from None
    if json_out:
        emit_json(out)
        return
    m, e = out["machine"], out["effect"]
    typer.echo(f"machine: {m['loader']} + {m['implement']}" + (f", fleet machine {m['fleet_machine']}" if m["fleet_machine"] else ""))
    typer.echo(f"hidden effect: {e['name']} ({e['what']})")
    typer.echo(f"found: {', '.join(out['model']['found']) or 'nothing'}; deployed: {', '.join(out['model']['selected']) or 'nothing'} "
               f"(verdict: {out['model']['verdict']})")
    typer.echo(f"deployed: {'yes' if out['deployed'] else 'no'} ({out['deployed_why']})")
    rows = [[label, out[label]["model"], out[label]["max_error_fs_pct"], out[label]["rms_error_fs_pct"],
             f"{out[label]['trusted_lifts']} of {len(out[label]['per_run'])}"] for label in ("before", "after", "after_firmware")]
    console().print(table("payload.rls online error on the test lifts", ["", "model", "max % FS", "rms % FS", "trusted lifts"], rows))
    for n in out["notes"]:
        typer.echo(f"note: {n}")
    typer.echo(f"files: {folder}")


def register(app: typer.Typer) -> None:
    app.command("identify", no_args_is_help=True)(identify_cmd)
