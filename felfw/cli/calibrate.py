"""felfw calibrate sensors LOG: angle offsets and extension-sensor gain/bias (eq. 6.1) from a sweep."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer

from felfw.cli.common import ConfigOpt, ImplementOpt, JsonOpt, LoaderOpt, emit_json, load
from felfw.errors import ConfigError, DataError

JOINTS = {"theta1": ("x1", "lift"), "theta2": ("x2", "tilt")}


def _machine_layer_path(machine_config: Optional[Path], machine_name: str) -> Path:
    if machine_config is not None:
        return machine_config
    from felfw.config.loader import deploy_dir

    return deploy_dir() / "machines" / f"{machine_name}.yaml"


def write_calibration_layer(path: Path, values: dict[str, float]) -> None:
    """Set the `calibration:` keys of a machine layer, keeping every other key of the file."""
    import yaml

    doc: dict = {}
    if path.exists():
        try:
            doc = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path}: not valid YAML: {str(exc).splitlines()[0]}") from None
        if not isinstance(doc, dict):
            raise ConfigError(f"{path}: expected a mapping of config sections")
    section = doc.get("calibration") or {}
    if not isinstance(section, dict):
        raise ConfigError(f"{path}: calibration: expected a mapping")
    section.update(values)
    doc["calibration"] = section
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text("# machine layer; the calibration section is written by `felfw calibrate sensors`\n"
                   + yaml.safe_dump(doc, sort_keys=False))
    tmp.replace(path)


def calibrate_sensors(log: Path, loader: str, implement: str, config: list[Path], machine_config: Optional[Path],
                      joints: list[str]) -> tuple[dict, Path, dict[str, float]]:
    from felfw.dataset import read_run_csv
    from felfw.estimation.sensor_calibration import CurrentCalibration, calibrate_joint, calibration_layer
    from felfw.model import LoaderModel

    bad = [j for j in joints if j not in JOINTS]
    if bad:
        raise ConfigError(f"--joint {bad[0]}: expected one of {', '.join(JOINTS)}")
    files = list(config or [])
    if machine_config is not None and machine_config.exists():
        files.append(machine_config)
    cfg = load(loader, implement, files)
    layer = _machine_layer_path(machine_config, cfg.machine.name)
    if machine_config is None and layer.exists() and layer not in files:
        cfg = load(loader, implement, files + [layer])
    model = LoaderModel.from_config(cfg)
    data = read_run_csv(log)  # no loader range check: raw angles carry the unknown offsets
    cal = cfg.calibration
    results = []
    for joint in joints:
        xcol, cylinder = JOINTS[joint]
        if xcol not in data:
            raise DataError(f"{log}: no column {xcol}: calibrating {joint} needs the cylinder extension sensor")
        i = joint[-1]
        current = CurrentCalibration(math.radians(getattr(cal, f"theta{i}_offset_deg")), getattr(cal, f"x{i}_gain"),
                                     getattr(cal, f"x{i}_offset_m"))
        theta_raw, x_raw = current.raw(data[joint], data[xcol])
        results.append(calibrate_joint(getattr(model, cylinder), joint, theta_raw, x_raw))
    report = {"log": str(log), "loader": cfg.loader.model, "implement": cfg.implement.name,
              "machine": cfg.machine.name, "machine_config": str(layer),
              "joints": {r.joint: {"offset_deg": r.offset_deg, "offset_std_deg": math.degrees(r.offset_std_rad),
                                   "gain": r.gain, "bias_m": r.bias_m, "max_extension_error_m": r.max_error_m,
                                   "rms_extension_error_m": r.rms_error_m, "samples": r.samples,
                                   "span_deg": math.degrees(r.span_rad)} for r in results}}
    return report, layer, calibration_layer(results)


def register(app: typer.Typer) -> None:
    cal_app = typer.Typer(help="calibrate the machine's sensors", no_args_is_help=True)

    @cal_app.command("sensors")
    def sensors(log: Path = typer.Argument(..., help="CSV run of a manual sweep over the joint range, recorded with "
                                                     "the machine's current calibration (raw while uncalibrated)"),
                loader: str = LoaderOpt, implement: str = ImplementOpt,
                config: Optional[list[Path]] = ConfigOpt,
                machine_config: Optional[Path] = typer.Option(
                    None, "--machine-config", help="the machine layer to write (default deploy/machines/<machine>.yaml)"),
                joint: Optional[list[str]] = typer.Option(None, "--joint", help="theta1 and/or theta2 (default: both)"),
                dry_run: bool = typer.Option(False, "--dry-run", help="report only, write nothing"),
                json_out: bool = JsonOpt) -> None:
        """Fit angle offsets (outer, scipy) and extension gain/bias (inner, least squares), eq. 6.1,
        and write them into the machine's calibration layer."""
        report, layer, values = calibrate_sensors(log, loader, implement, config or [], machine_config,
                                                  joint or list(JOINTS))
        report["calibration"] = values
        report["written"] = not dry_run
        if not dry_run:
            write_calibration_layer(layer, values)
        if json_out:
            emit_json(report)
            return
        for name, r in report["joints"].items():
            typer.echo(f"{name}: offset {r['offset_deg']:+.3f} deg (+-{r['offset_std_deg']:.3f}), gain {r['gain']:.5f}, "
                       f"bias {r['bias_m'] * 1000:+.2f} mm, max extension error {r['max_extension_error_m'] * 1000:.2f} mm "
                       f"over {r['span_deg']:.0f} deg, {r['samples']} samples")
        typer.echo(f"{'would write' if dry_run else 'wrote'} calibration to {layer}")

    app.add_typer(cal_app, name="calibrate")
