"""felfw sil: distributed sim-in-the-loop across network namespaces (deploy/sil, needs root).

    felfw sil check [--only NAME] [--json]     network, credentials, ACL and link-cut checks
    felfw sil run [--scenario S] [--duration D] [--json]
                                               the scenario split over firmware, plant and tools
                                               hosts in lockstep, compared with the in-process run
    felfw sil firmware | plant ...             the two sides of a split run (used by the rig)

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


def signal_tracer(sched, duration_s: float):
    """The runtime's trace recorder for every signal, plus each sample's stamp (for staleness)."""
    import numpy as np

    from felfw.runtime import TraceRecorder

    class SignalTracer(TraceRecorder):
        def __init__(self) -> None:
            super().__init__(sched, ["*"], int(round(duration_s * sched.rate_hz)))
            self.stamp = np.full_like(self.data, np.nan)

        def __call__(self, k: int, t: float) -> None:
            i = self.n
            super().__call__(k, t)
            if i < self.n:
                for j, sig in enumerate(self._sigs):
                    self.stamp[j, i] = sig.stamp

        def save(self, path: Path) -> None:
            n = self.n
            arrays = {"t": self.t[:n]}
            for j, name in enumerate(self.names):
                arrays[f"sig.{name}"] = self.data[j, :n]
                arrays[f"valid.{name}"] = self.valid[j, :n]
                arrays[f"stamp.{name}"] = self.stamp[j, :n]
            np.savez(path, **arrays)

    tracer = SignalTracer()
    sched.after_tick.append(tracer)
    return tracer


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
        only: Optional[list[str]] = typer.Option(None, "--only", help="isolation, credentials, tool_cannot_command, link_cut, firmware_link_cut"),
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

    @sil_app.command("run")
    def run_cmd(
        scenario: str = typer.Option("work-cycle", "--scenario", "-s", help="scenario (felfw sim --list)"),
        duration: float = typer.Option(20.0, "--duration", "-d", help="seconds of scenario time"),
        seed: int = typer.Option(3, "--seed", help="sensor noise seed"),
        payload: Optional[str] = typer.Option("half", "--payload", help="empty | half | full | kg"),
        loader: str = LoaderOpt,
        implement: str = ImplementOpt,
        workdir: Optional[Path] = typer.Option(None, "--workdir", help="folder for configs, traces and the log"),
        json_out: bool = JsonOpt,
    ) -> None:
        """Split run in lockstep across the hosts; exit 1 unless bit-identical to the in-process run."""
        split = sil_module("split")
        with _rig(workdir) as rig:
            result = split.lockstep_run(rig, scenario, duration, seed, payload, loader, implement)
        if json_out:
            emit_json(result)
        else:
            c = result["comparison"]
            verdict = "bit-identical" if c["identical"] else f"DIFFERENT in {', '.join(c['mismatched']) or 'the clock'}"
            typer.echo(f"{scenario}: {result['ticks']} ticks over the network in {result['wall_s']} s, "
                       f"{c['signals']} signals {verdict}; logger {result['logger']}")
        if not result["ok"]:
            raise typer.Exit(1)

    @sil_app.command("firmware")
    def firmware_cmd(
        out: Path = typer.Argument(..., help="the trace file to write (.npz: t and per signal value, valid, stamp)"),
        loader: str = LoaderOpt,
        implement: str = ImplementOpt,
        config: Optional[list[Path]] = ConfigOpt,
        duration: float = typer.Option(..., "--duration", "-d", help="seconds of loop time to run"),
        realtime: bool = typer.Option(False, "--realtime", help="wall clock; default stepped (paced by the lockstep)"),
        json_out: bool = JsonOpt,
    ) -> None:
        """The firmware side of a split run: the loop with the bus on, every signal traced."""
        from felfw.runtime import run

        if out.suffix != ".npz":
            raise UserError(f"{out}: a trace file name must end in .npz")
        if not out.parent.is_dir():
            raise UserError(f"{out}: folder {out.parent} does not exist")
        cfg = load(loader, implement, config)
        tracer: dict = {}
        result = run(cfg, duration, realtime=realtime, bus=True,
                     on_started=lambda sched: tracer.setdefault("t", signal_tracer(sched, duration)))
        tracer["t"].save(out)
        summary = {"trace": str(out), "ticks": result.report["ticks"], "signals": sorted(tracer["t"].names),
                   "overruns": result.report["overruns"], "faults": result.faults}
        if json_out:
            emit_json(summary)
        else:
            typer.echo(f"{out}: {summary['ticks']} ticks, {len(summary['signals'])} signals, {len(result.faults)} faults")

    @sil_app.command("plant")
    def plant_cmd(
        loader: str = LoaderOpt,
        implement: str = ImplementOpt,
        config: Optional[list[Path]] = ConfigOpt,
        zenoh_config: Path = typer.Option(..., "--zenoh-config", help="the plant's Zenoh client config (deploy/zenoh)"),
        scenario: str = typer.Option("work-cycle", "--scenario", "-s", help="scenario name (felfw sim --list) or YAML path"),
        lockstep: bool = typer.Option(False, "--lockstep", help="in lockstep with the firmware's ticks"),
        realtime: bool = typer.Option(False, "--realtime", help="on the wall clock"),
        seed: int = typer.Option(0, "--seed", help="sensor noise and fault seed"),
        payload: Optional[str] = typer.Option(None, "--payload", help="empty | half | full | kg"),
        duration: Optional[float] = typer.Option(None, "--duration", help="seconds (lockstep default: until the firmware stops)"),
        timeout: float = typer.Option(10.0, "--timeout", help="give up after this long without the firmware [s]"),
        json_out: bool = JsonOpt,
    ) -> None:
        """The remote plant (sim/remote.py) as an authenticated client of the router."""
        from felfw.bus.session import make_config, open_session
        from felfw.cli.sim import _payload
        from sim.remote import RemotePlant
        from sim.session import SimSession

        if lockstep == realtime:
            raise UserError("sil plant: give one of --lockstep, --realtime")
        cfg = load(loader, implement, config)
        sim = SimSession(cfg, scenario, seed=seed, payload=_payload(payload) if payload else None)
        session = open_session(make_config(config_file=str(zenoh_config)))
        try:
            report = RemotePlant(session, sim, cfg.machine.name, timeout_s=timeout).serve(lockstep, duration)
        finally:
            session.close()
        if json_out:
            emit_json(report)
        else:
            typer.echo(f"plant ({report['mode']}): {report['ticks']} ticks, stopped by {report['stopped_by']}")

    app.add_typer(sil_app, name="sil")
