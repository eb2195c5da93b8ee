"""felfw imu decode FILE: decode an Xsens-style capture (raw serial bytes) and count what is in it."""

from __future__ import annotations

from pathlib import Path

import typer

from felfw.cli.common import JsonOpt, emit_json
from felfw.errors import DataError

READ_CHUNK = 1 << 16


def decode_capture(path: Path, mtdata_orientation: str = "euler", mtdata_calibrated: bool = True,
                   mtdata_temperature: bool = False, mtdata_counter: bool = True) -> dict:
    from felfw.drivers.xsens import MTDataLayout, OrientationMode, XsensStreamDecoder

    try:
        layout = MTDataLayout(mtdata_temperature, mtdata_calibrated, OrientationMode(mtdata_orientation), mtdata_counter)
    except ValueError:
        raise DataError(f"--mtdata-orientation {mtdata_orientation!r}: expected one of "
                        f"{', '.join(m.value for m in OrientationMode)}") from None
    stream = XsensStreamDecoder(layout)
    first = last = None
    try:
        with open(path, "rb") as f:
            while chunk := f.read(READ_CHUNK):
                for s in stream.feed(chunk):
                    if first is None:
                        first = s
                    last = s
    except FileNotFoundError:
        raise DataError(f"{path}: no such file") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot read: {exc.strerror or exc}") from None
    for s in stream.finish():  # whole messages hidden behind a truncated last candidate
        if first is None:
            first = s
        last = s
    out = stream.summary()
    out["first"] = first.as_dict() if first else None
    out["last"] = last.as_dict() if last else None
    return out


def register(app: typer.Typer) -> None:
    imu_app = typer.Typer(help="the tractor IMU (Xsens-style serial framing)", no_args_is_help=True)

    @imu_app.command("decode")
    def decode(file: Path = typer.Argument(..., help="capture of the raw serial byte stream"),
               mtdata_orientation: str = typer.Option("euler", help="legacy MTData layout: euler, quaternion, matrix, none"),
               mtdata_calibrated: bool = typer.Option(True, help="legacy MTData carries acc, gyr, mag"),
               mtdata_temperature: bool = typer.Option(False, help="legacy MTData starts with the temperature"),
               mtdata_counter: bool = typer.Option(True, help="legacy MTData ends with the sample counter"),
               json_out: bool = JsonOpt) -> None:
        """Count messages, corrupt messages and resyncs; show the first and last message decoded."""
        out = decode_capture(file, mtdata_orientation, mtdata_calibrated, mtdata_temperature, mtdata_counter)
        if json_out:
            emit_json(out)
            return
        typer.echo(f"{out['messages']} messages, {out['corrupt']} corrupt, {out['resyncs']} resyncs, "
                   f"{out['lost']} lost by the counter, {out['skipped_bytes']} bytes skipped")
        for which in ("first", "last"):
            if out[which]:
                typer.echo(f"{which}: {out[which]}")

    app.add_typer(imu_app, name="imu")
