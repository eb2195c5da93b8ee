"""Shared pieces of the CLI: config options, JSON output, tables, progress."""

from __future__ import annotations

import json
import math
import os
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterable, Iterator, Optional

import typer

from felfw.bus.encoding import jsonable
from felfw.errors import UserError

LoaderOpt = typer.Option("RL-80", "--loader", "-l", help="loader model (deploy/loaders/<L>.yaml)")
ImplementOpt = typer.Option("bucket-200", "--implement", "-i", help="implement (deploy/implements/<I>.yaml)")
ConfigOpt = typer.Option(None, "--config", "-c", help="machine layer(s) on top: a YAML file or a name in deploy/machines/")
JsonOpt = typer.Option(False, "--json", help="print one JSON object on stdout")
ConnectOpt = typer.Option("tcp/127.0.0.1:7447", "--connect", help="Zenoh endpoint of the firmware")
MachineOpt = typer.Option("*", "--machine", "-m", help="machine name (key chunk); * for any")
ZenohConfigOpt = typer.Option(None, "--zenoh-config", help="a Zenoh JSON5 client config (router login on a cab computer); "
                              "replaces --connect")


def load(loader: str, implement: str, config: Optional[list[Path]] = None, overrides: dict | None = None):
    from felfw.config import load_config

    return load_config(loader=loader, implement=implement, files=[str(c) for c in (config or [])], overrides=overrides)


def emit_json(obj: Any) -> None:
    sys.stdout.write(json.dumps(obj, indent=None, separators=(",", ": "), default=_default, allow_nan=False) + "\n")
    sys.stdout.flush()


def _default(obj: Any) -> Any:
    if isinstance(obj, Path):
        return str(obj)
    return jsonable(obj)  # arrays and pydantic models, as on the bus


def console(stderr: bool = False):
    from rich.console import Console

    return Console(stderr=stderr, highlight=False)


def table(title: str, columns: list[str], rows: list[list[Any]]):
    from rich.table import Table

    t = Table(title=title, title_justify="left")
    for c in columns:
        t.add_column(c, justify="right" if c not in ("name", "signal", "plugin", "key", "what", "plane", "unit", "type") else "left")
    for r in rows:
        t.add_row(*[("" if v is None else f"{v:.4g}" if isinstance(v, float) else str(v)) for v in r])
    return t


@contextmanager
def progress(description: str, enabled: bool = True) -> Iterator[Any]:
    """A progress bar on stderr; yields update(done, total)."""
    if not enabled or not sys.stderr.isatty():
        yield lambda done, total: None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(TextColumn(description), BarColumn(), TextColumn("{task.percentage:>3.0f}%"), TimeRemainingColumn(),
                  console=console(stderr=True), transient=True) as bar:
        task = bar.add_task(description, total=1.0)
        yield lambda done, total: bar.update(task, completed=min(1.0, done / total) if total else 0.0)


def parse_assignments(items: list[str]) -> dict[str, Any]:
    """['kp=2.5', 'mode=world'] -> {'kp': 2.5, 'mode': 'world'} (values parsed as YAML scalars)."""
    import yaml

    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise UserError(f"{item!r}: expected key=value")
        key, _, raw = item.partition("=")
        try:
            out[key.strip()] = yaml.safe_load(raw)
        except yaml.YAMLError:
            out[key.strip()] = raw
    return out


# -- checks every command shares ----------------------------------------------------------------
def check_endpoint(value: str, option: str = "--connect") -> str:
    """A Zenoh endpoint as Zenoh itself parses it; a bad one is one line without Rust paths."""
    import zenoh

    try:
        zenoh.Config().insert_json5("connect/endpoints", json.dumps([value]))
    except Exception:
        raise UserError(f"{option} {value}: not a Zenoh endpoint (expected <protocol>/<address>, "
                        "e.g. tcp/127.0.0.1:7447)") from None
    return value


def check_seconds(value: Optional[float], option: str = "--duration") -> Optional[float]:
    """None (no limit) or a finite positive number of seconds: inf would run forever unseen."""
    if value is None:
        return None
    if not math.isfinite(value) or value <= 0:
        hint = "; leave it out to run until stopped" if value == math.inf else ""
        raise UserError(f"{option} {value:g}: expected a finite positive number of seconds{hint}")
    return value


def check_output(path: Path, *, inputs: Iterable[Path] = (), force: bool | None = None, option: str = "--output",
                 existing_ok: bool = True) -> Path:
    """Refuse an output file that would destroy data: one of the inputs, an existing file where
    existing_ok is False (a log), a folder, or a file in a read-only folder. force: the
    command's --force (True allows the overwrite; it never makes a folder a file); None: the
    command has no --force, so the error does not offer one."""
    path = Path(path)
    label = f"{option} {path}" if option else str(path)
    if path.is_dir():
        raise UserError(f"{label}: is a folder; name the file to write")
    if path.exists():
        for src in inputs:
            if Path(src).exists() and os.path.samefile(path, src) and not force:
                raise UserError(f"{label}: is an input of this command; write elsewhere"
                                + ("" if force is None else " or add --force"))
        if not existing_ok and not force:
            raise UserError(f"{label}: exists; choose a new name" + ("" if force is None else " or add --force to replace it"))
    if path.parent.is_dir() and not os.access(path.parent, os.W_OK):
        raise UserError(f"{label}: folder {path.parent} is not writable")
    return path


@contextmanager
def atomic_output(path: Path) -> Iterator[Path]:
    """A temporary name beside path; renamed onto path when the block succeeds, removed when it
    fails or is interrupted, so path is either the old file or the complete new one."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.part{path.suffix}")  # the suffix picks a writer's format
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
