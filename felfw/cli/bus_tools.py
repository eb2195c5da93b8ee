"""Live tools on the bus: felfw ls, felfw echo, felfw param get|set."""

from __future__ import annotations

import json
import threading
import time
from typing import Optional

import typer

from felfw.bus import keys
from felfw.bus.encoding import decode_signal, encode_json, zenoh_encoding
from felfw.cli.common import ConnectOpt, JsonOpt, MachineOpt, ZenohConfigOpt, console, emit_json, parse_assignments, table
from felfw.errors import UserError


def query_json(session, selector: str, payload: dict | None = None, timeout_s: float = 2.0) -> list[tuple[bool, dict]]:
    """(ok, body) of every reply to a JSON query."""
    kwargs = {"timeout": timeout_s}
    if payload is not None:
        kwargs.update(payload=encode_json(payload), encoding=zenoh_encoding("param"))
    out = []
    for reply in session.get(selector, **kwargs):
        if reply.ok is not None:
            out.append((True, json.loads(reply.ok.payload.to_bytes())))
        else:
            try:
                out.append((False, json.loads(reply.err.payload.to_bytes())))
            except ValueError:
                out.append((False, {"error": reply.err.payload.to_string()}))
    return out


def fetch_catalogue(session, machine: str) -> dict[str, dict]:
    """{(machine, name): entry} from every firmware's fel/{machine}/meta."""
    cat = {}
    for ok, body in query_json(session, f"{keys.PREFIX}/{machine}/meta"):
        if ok:
            for s in body.get("signals", []):
                cat[(body["machine"], s["name"])] = s
    return cat


def register(app: typer.Typer) -> None:
    @app.command("ls")
    def ls_cmd(duration: float = typer.Option(2.0, "--duration", "-d", help="seconds to listen"),
               machine: str = MachineOpt, connect: str = ConnectOpt, zenoh_config: Optional[str] = ZenohConfigOpt,
               json_out: bool = JsonOpt) -> None:
        """List live signals with their measured and configured rates."""
        from felfw.bus.session import tool_session

        counts: dict[str, list] = {}
        lock = threading.Lock()

        def on_sample(sample) -> None:
            key = str(sample.key_expr)
            try:
                s = decode_signal(sample.payload.to_bytes())
            except ValueError:
                return
            with lock:
                e = counts.setdefault(key, [0, None])
                e[0] += 1
                e[1] = s

        with tool_session(connect, config_file=zenoh_config) as session:
            cat = fetch_catalogue(session, machine)
            subs = [session.declare_subscriber(f"{keys.PREFIX}/{machine}/{plane}/**", on_sample)
                    for plane in keys.PLANE_KEYS.values()]
            time.sleep(duration)
            for sub in subs:
                sub.undeclare()
        rows = []
        for key in sorted(counts):
            parsed = keys.parse_signal_key(key)
            if parsed is None:
                continue
            m, plane, name = parsed
            n, last = counts[key]
            meta = cat.get((m, name), {})
            rows.append({"key": key, "machine": m, "name": name, "plane": plane, "unit": meta.get("unit"),
                         "rate_hz": round(n / duration, 2), "configured_rate_hz": meta.get("rate_hz"),
                         "value": last.value, "valid": last.valid, "seq": last.seq})
        if json_out:
            emit_json({"duration_s": duration, "signals": rows})
            return
        if not rows:
            raise UserError(f"no signals seen on {connect} in {duration:g} s: is felfw run going?")
        machines = sorted({r["machine"] for r in rows})
        console().print(table(f"live signals of {', '.join(machines)} ({duration:g} s)",
                              ["plane", "signal", "unit", "Hz", "configured Hz", "value", "valid"],
                              [[r["plane"], r["name"], r["unit"], r["rate_hz"], r["configured_rate_hz"], r["value"], r["valid"]]
                               for r in rows]))

    @app.command("echo")
    def echo_cmd(key: str = typer.Argument(..., help="a signal name (theta1) or a key expression (fel/demo/sig/*)"),
                 count: Optional[int] = typer.Option(None, "--count", "-n", help="stop after N samples"),
                 duration: Optional[float] = typer.Option(None, "--duration", "-d", help="stop after S seconds"),
                 machine: str = MachineOpt, connect: str = ConnectOpt, zenoh_config: Optional[str] = ZenohConfigOpt,
                 json_out: bool = JsonOpt) -> None:
        """Print the samples of a signal as they arrive."""
        from felfw.bus.session import tool_session

        if "/" not in key:
            keys.chunk(key, "signal name") if key != "*" else None
            selectors = [f"{keys.PREFIX}/{machine}/sig/{key}", f"{keys.PREFIX}/{machine}/cmd/{key}"]
        else:
            selectors = [key]
        if count is None and duration is None and json_out:
            count = 10
        samples: list[dict] = []
        done = threading.Event()

        def on_sample(sample) -> None:
            if done.is_set():
                return
            try:
                s = decode_signal(sample.payload.to_bytes())
                rec = {"key": str(sample.key_expr), "stamp": s.stamp, "value": s.value, "valid": s.valid, "seq": s.seq}
            except ValueError:
                rec = {"key": str(sample.key_expr), "payload": sample.payload.to_string()}
            samples.append(rec)
            if not json_out:
                if "value" in rec:
                    print(f"{rec['key']}  t={rec['stamp']:.3f}  {rec['value']:.6g}  {'valid' if rec['valid'] else 'INVALID'}  seq={rec['seq']}",
                          flush=True)
                else:
                    print(f"{rec['key']}  {rec['payload']}", flush=True)
            if count is not None and len(samples) >= count:
                done.set()

        with tool_session(connect, config_file=zenoh_config) as session:
            subs = [session.declare_subscriber(sel, on_sample) for sel in selectors]
            try:
                done.wait(timeout=duration)
            except KeyboardInterrupt:
                pass
            done.set()
            for sub in subs:
                sub.undeclare()
        if json_out:
            emit_json({"selectors": selectors, "samples": samples[: count or None]})
        elif not samples:
            raise UserError(f"no samples on {', '.join(selectors)}")

    param_app = typer.Typer(help="read or change a running plugin's parameters", no_args_is_help=True)

    @param_app.command("get")
    def param_get(plugin: str, machine: str = MachineOpt, connect: str = ConnectOpt,
                  zenoh_config: Optional[str] = ZenohConfigOpt, json_out: bool = JsonOpt) -> None:
        """Show a plugin's current parameters."""
        _param_call(plugin, None, machine, connect, zenoh_config, json_out)

    @param_app.command("set")
    def param_set(plugin: str, assignments: list[str] = typer.Argument(..., help="key=value ..."),
                  machine: str = MachineOpt, connect: str = ConnectOpt, zenoh_config: Optional[str] = ZenohConfigOpt,
                  json_out: bool = JsonOpt) -> None:
        """Change parameters; the plugin's own model validates them and the running loop takes them next tick."""
        _param_call(plugin, parse_assignments(assignments), machine, connect, zenoh_config, json_out)

    app.add_typer(param_app, name="param")


def _param_call(plugin: str, changes: dict | None, machine: str, connect: str, zenoh_config: str | None,
                json_out: bool) -> None:
    from felfw.bus.session import tool_session

    try:
        keys.chunk(plugin, "plugin name")
    except ValueError as exc:
        raise UserError(str(exc)) from None
    with tool_session(connect, config_file=zenoh_config) as session:  # machine may be '*': any firmware
        replies = query_json(session, f"{keys.PREFIX}/{machine}/param/{plugin}", {"set": changes} if changes else {})
    if not replies:
        raise UserError(f"no firmware answered for plugin {plugin!r} on {connect}: is felfw run going?")
    ok, body = replies[0]
    if not ok:
        raise UserError(f"refused: {body.get('error', body)}")
    if json_out:
        emit_json(body)
    else:
        typer.echo(f"{body['plugin']} ({body['type']}):")
        for k, v in body["params"].items():
            typer.echo(f"  {k}: {v}")
