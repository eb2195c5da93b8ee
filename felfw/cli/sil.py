"""felfw sil: distributed sim-in-the-loop across network namespaces (deploy/sil, needs root).

    felfw sil check [--only NAME] [--json]     network, credentials, ACL and link-cut checks
    felfw sil run --scenario S [--duration D] [--json]
                                               the scenario split over firmware, plant and tools
                                               hosts in lockstep, compared with the in-process run

The rig (deploy/sil/rig.py) lives in the deploy folder, next to the router and the Zenoh
configs it uses, so an installed cab computer runs it from $FELFW_DEPLOY_DIR like the rest.
"""

from __future__ import annotations

import importlib.util
import sys
import tempfile
from pathlib import Path
from typing import Optional

import typer

from felfw.cli.common import ConfigOpt, ImplementOpt, JsonOpt, LoaderOpt, emit_json, load
from felfw.errors import UserError


def deploy_module(relpath: str):
    """A script under the deploy folder (deploy/router.py, deploy/sil/rig.py, ...) as a module:
    the deploy folder is copied to the cab computer as is and is not a Python package."""
    from felfw.config.loader import deploy_dir

    path = deploy_dir() / relpath
    if not path.is_file():
        raise UserError(f"{path}: not found; felfw sil needs the deploy folder (set FELFW_DEPLOY_DIR)")
    mod_name = "felfw_deploy_" + relpath.removesuffix(".py").replace("/", "_")
    if mod_name in sys.modules:
        return sys.modules[mod_name]
    spec = importlib.util.spec_from_file_location(mod_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module
    spec.loader.exec_module(module)
    return module


def sil_module(name: str):
    return deploy_module(f"sil/{name}.py")


def _rig(workdir: Optional[Path]):
    rig_mod = sil_module("rig")
    reason = rig_mod.unavailable_reason()
    if reason:
        raise UserError(f"sil: cannot build the network namespaces: {reason}")
    return rig_mod.Rig(workdir or Path(tempfile.mkdtemp(prefix="felfw-sil-")))


def _print_checks(result: dict) -> None:
    for name, figures in result.items():
        if name == "ok":
            continue
        verdict = "ok" if figures["ok"] else "FAILED"
        details = ", ".join(f"{k}={v}" for k, v in figures.items() if k != "ok")
        typer.echo(f"{name:<20} {verdict:<7} {details}")
    typer.echo("all checks passed" if result["ok"] else "some checks FAILED")


def register(app: typer.Typer) -> None:
    sil_app = typer.Typer(help="distributed sim-in-the-loop in network namespaces (root)", no_args_is_help=True)

    @sil_app.command("check")
    def check_cmd(
        only: Optional[list[str]] = typer.Option(None, "--only", help="isolation, credentials, tool_cannot_command, link_cut"),
        workdir: Optional[Path] = typer.Option(None, "--workdir", help="folder for configs and logs (default: a new temp folder)"),
        json_out: bool = JsonOpt,
    ) -> None:
        """Build the rig, run the network checks, tear it down; exit 1 if any check failed."""
        checks = sil_module("checks")
        unknown = sorted(set(only or []) - set(checks.ALL))
        if unknown:
            raise UserError(f"--only {', '.join(unknown)}: unknown check; checks: {', '.join(checks.ALL)}")
        with _rig(workdir) as rig:
            result = checks.run_checks(rig, only)
        if json_out:
            emit_json(result)
        else:
            _print_checks(result)
        if not result["ok"]:
            raise typer.Exit(1)

    @sil_app.command("firmware")
    def firmware_cmd(
        out: Path = typer.Argument(..., help="the trace file to write (.npz: t and one array per signal)"),
        loader: str = LoaderOpt,
        implement: str = ImplementOpt,
        config: Optional[list[Path]] = ConfigOpt,
        duration: float = typer.Option(..., "--duration", "-d", help="seconds of loop time to run"),
        record: list[str] = typer.Option(["*"], "--record", help="signals to record (* for all)"),
        realtime: bool = typer.Option(False, "--realtime", help="wall clock; default stepped (paced by the lockstep)"),
        json_out: bool = JsonOpt,
    ) -> None:
        """The firmware side of a split run: the loop with the bus on, every signal traced."""
        import numpy as np

        from felfw.runtime import run

        if out.suffix != ".npz":
            raise UserError(f"{out}: a trace file name must end in .npz")
        if not out.parent.is_dir():
            raise UserError(f"{out}: folder {out.parent} does not exist")
        cfg = load(loader, implement, config)
        result = run(cfg, duration, realtime=realtime, bus=True, record=record)
        np.savez(out, t=result.t, **{f"sig.{name}": values for name, values in result.trace.items()})
        summary = {"trace": str(out), "ticks": result.report["ticks"], "signals": sorted(result.trace),
                   "faults": result.faults}
        if json_out:
            emit_json(summary)
        else:
            typer.echo(f"{out}: {summary['ticks']} ticks, {len(summary['signals'])} signals, {len(result.faults)} faults")

    app.add_typer(sil_app, name="sil")
