"""felfw plot: signals of a log as a figure; --report draws the demo's report panels."""

from __future__ import annotations

from pathlib import Path

import typer

from felfw.cli.common import JsonOpt, emit_json
from felfw.errors import UserError


def register(app: typer.Typer) -> None:
    @app.command("plot")
    def plot_cmd(
        file: Path = typer.Argument(..., help="an MCAP log (OUT.mcap of a rotated recording finds its parts)"),
        signals: list[str] = typer.Argument(None, help="signal names; signals with the same unit share a panel"),
        out: Path = typer.Option(..., "--out", "-o", help="the figure: .png, .svg or .pdf"),
        report: bool = typer.Option(False, "--report", help="the demo report: gamma, boom, pressures, payload, faults"),
        json_out: bool = JsonOpt,
    ) -> None:
        """Plot signals of a log against their sample time."""
        from felfw import plots
        from felfw.logbook.reader import read_log

        log = read_log([file])
        if report:
            names = [n for n in plots.KNOWN_UNITS if n in log.signals]
            traces = plots.traces_from_log(log, names)
            faults = log.faults()
            path = plots.demo_report(traces, faults, out, title=str(file))
        else:
            if not signals:
                raise UserError(f"name the signals to plot (the log has: {', '.join(sorted(log.signals))}), or use --report")
            traces = plots.traces_from_log(log, signals)
            path = plots.plot_signals(traces, out, title=str(file))
        if json_out:
            emit_json({"out": str(path), "signals": sorted(traces),
                       "samples": {n: int(tr.t.size) for n, tr in traces.items()}})
