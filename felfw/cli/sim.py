"""felfw sim: the scenario library, the remote plant over Zenoh, campaigns and data sets.

    felfw sim --list [--json]
    felfw sim --loader L --implement I --scenario S --lockstep|--realtime [--listen EP] [--connect EP]
    felfw sim --batch lift-slow,lower-fast,... [--processes N] --json
    felfw sim --record DIR [--payloads empty,half,full] [--test-payloads 0.2,0.5,0.8]
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer

from felfw.cli.common import ConfigOpt, ImplementOpt, JsonOpt, LoaderOpt, console, emit_json, load, progress, table
from felfw.errors import UserError


PLANT_ENDPOINT = "tcp/127.0.0.1:7450"  # beside the firmware's default 7447 on one host


def _list(json_out: bool) -> None:
    from sim.scenario import load_scenario, list_scenarios

    rows = []
    for name in list_scenarios():
        sc = load_scenario(name)
        rows.append({"name": name, "duration_s": sc.duration_s, "description": sc.description})
    if json_out:
        emit_json({"scenarios": rows})
        return
    con = console()
    con.print(table(f"simulator scenarios ({len(rows)})", ["name", "duration s", "what"],
                    [[r["name"], r["duration_s"], r["description"]] for r in rows]))


def _split(text: Optional[str]) -> list[str]:
    return [s.strip() for s in (text or "").split(",") if s.strip()]


def _payload(item: str) -> Any:
    try:
        return float(item)
    except ValueError:
        return item


def _remote(cfg, scenario: str, lockstep: bool, seed: int, payload: Optional[str], effects: str,
            duration: Optional[float], timeout: float, listen: list[str], connect: list[str]) -> dict:
    from felfw.bus.session import make_config, open_session
    from sim.remote import RemotePlant
    from sim.session import SimSession

    sim = SimSession(cfg, scenario, seed=seed, payload=_payload(payload) if payload else None, effects=effects)  # type: ignore[arg-type]
    try:
        conf = make_config("peer", listen, connect, cfg.bus.scouting_multicast)
    except Exception as exc:
        raise UserError(f"sim --listen {listen} --connect {connect}: {str(exc).splitlines()[0][:160]}") from None
    session = open_session(conf)
    try:
        return RemotePlant(session, sim, cfg.machine.name, timeout_s=timeout).serve(lockstep, duration)
    finally:
        session.close()


def register(app: typer.Typer) -> None:
    @app.command("sim")
    def sim_cmd(
        list_: bool = typer.Option(False, "--list", help="list the scenario library"),
        loader: str = LoaderOpt,
        implement: str = ImplementOpt,
        config: Optional[list[Path]] = ConfigOpt,
        scenario: str = typer.Option("work-cycle", "--scenario", "-s", help="scenario name (--list) or YAML path"),
        lockstep: bool = typer.Option(False, "--lockstep", help="remote plant in lockstep with the firmware's ticks"),
        realtime: bool = typer.Option(False, "--realtime", help="remote plant on the wall clock"),
        seed: int = typer.Option(0, "--seed", help="sensor noise and fault seed"),
        payload: Optional[str] = typer.Option(None, "--payload", help="empty | half | full | kg (overrides the scenario)"),
        effects: str = typer.Option("scenario", "--effects", help="hidden effects: scenario | none | all"),
        duration: Optional[float] = typer.Option(None, "--duration", help="seconds (default: lockstep until the firmware stops, realtime the scenario's)"),
        timeout: float = typer.Option(10.0, "--timeout", help="lockstep: give up after this long without the firmware [s]"),
        listen: Optional[list[str]] = typer.Option(None, "--listen", help=f"Zenoh endpoint(s) the plant listens on (default {PLANT_ENDPOINT})"),
        connect: Optional[list[str]] = typer.Option(None, "--connect", help="Zenoh endpoint(s) to connect to (default none: the firmware connects)"),
        batch: Optional[str] = typer.Option(None, "--batch", help="comma-separated scenarios to run in parallel processes"),
        processes: Optional[int] = typer.Option(None, "--processes", help="worker processes for --batch"),
        record: Optional[Path] = typer.Option(None, "--record", help="write a data set (CSV + dataset.json) to this folder"),
        payloads: str = typer.Option("empty,half,full", "--payloads", help="--record: calibration payloads (lift + lower each)"),
        test_payloads: str = typer.Option("0.2,0.45,0.7,0.9", "--test-payloads", help="--record: test lifts, fractions of full scale"),
        json_out: bool = JsonOpt,
    ) -> None:
        """The plant simulator: list scenarios, serve a remote plant over Zenoh, run campaigns, record data sets."""
        if effects not in ("scenario", "none", "all"):
            raise UserError(f"--effects {effects!r}: expected scenario, none or all")
        modes = sum(bool(x) for x in (list_, lockstep or realtime, batch, record))
        if modes != 1 or (lockstep and realtime):
            raise UserError("sim: give one of --list, --lockstep, --realtime, --batch S1,S2,..., --record DIR")
        if list_:
            _list(json_out)
            return
        if batch:
            from sim.batch import BatchJob, run_batch

            names = _split(batch)
            jobs = [BatchJob(loader, implement, s, seed=seed + i, payload=_payload(payload) if payload else None, effects=effects,
                             duration_s=duration) for i, s in enumerate(names)]
            result = run_batch(jobs, processes)
            out = result.summary()
            if json_out:
                emit_json(out)
                return
            rows = [[j["scenario"], j["seed"], j["realtime_factor"], j["faults"], j.get("error", "")] for j in out["per_job"]]
            console().print(table(f"batch: {out['jobs']} runs on {out['processes']} processes, "
                                  f"{out['aggregate_realtime_factor']}x aggregate", ["name", "seed", "factor", "faults", "error"], rows))
            return
        if record:
            from sim.recorder import record_dataset, standard_runs

            cfg = load(loader, implement, config)
            fs = cfg.full_scale_kg
            runs = standard_runs(tuple(_payload(p) for p in _split(payloads)), tuple(_payload(p) for p in _split(test_payloads)), fs)
            with progress("recording", enabled=not json_out):
                ds = record_dataset(record, loader, implement, runs, seed=seed, effects=effects)
            out = {"path": str(record), "loader": loader, "implement": implement, "full_scale_kg": fs,
                   "runs": [{"file": r.file, "role": r.role, "payload_kg": r.payload_kg, "samples": len(r)} for r in ds.runs]}
            if json_out:
                emit_json(out)
            else:
                console().print(table(f"data set {record}", ["name", "role", "payload kg", "samples"],
                                      [[r["file"], r["role"], r["payload_kg"], r["samples"]] for r in out["runs"]]))
            return
        cfg = load(loader, implement, config)
        out = _remote(cfg, scenario, lockstep, seed, payload, effects, duration, timeout,
                      [e for e in (listen or [PLANT_ENDPOINT]) if e], [e for e in (connect or []) if e])
        if json_out:
            emit_json(out)
        else:
            console().print(table(f"remote plant ({out['mode']})", ["what", "value"],
                                  [[k, v] for k, v in out.items() if not isinstance(v, dict)]))
