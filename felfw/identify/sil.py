"""`felfw identify --sil`: the residual loop end to end on a simulated machine, as a dealer would
run it (issue 15, item 5).

1. The dealer's calibration runs (lifts and lowerings with known loads) are recorded on the
   machine with its hidden effect (sim.recorder's runs, as the firmware logs them); the
   firmware's payload model (payload.rls, its default method or --model METHOD) is calibrated on them as
   `felfw payload calibrate` does.
2. Before: the firmware weighs test lifts on the same machine; what counts is payload.rls's own
   online estimate (the last trusted one of each lift, felfw.cli.demo.payload_figures).
3. The calibration runs and the test lifts are identified (felfw.identify.pipeline.identify, the
   firmware's model as the baseline) and the augmented model written as `felfw identify -o` does.
4. Deploy: a machine config layer: the sensor corrections the config's calibration section
   holds (angle offsets and gains, pressure gains and the lift force bias as p1a's zero, a
   channel delay) go into its `calibration:` section for the drivers, so ESL and payload.rls
   read corrected signals; payload.rls gets `method: identified` with the model file less
   those corrections (deployed-model.yaml), so each is applied exactly once.
5. After: the firmware weighs fresh test lifts (other seeds) with the deployed model, its
   drivers applying the layer.

The hidden effects are sensor errors of the simulator's scenario `sensors:` key (the magnitudes
of tests/identify/sim_sets.py) or the deviations of a fleet machine (sim.machine, `machine`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from felfw.errors import UserError
from felfw.estimation.methods import DEFAULT_METHOD, IDENTIFIED

# the simulator's sensor errors (scenario key `sensors`, sim.sensors): name -> (errors, what it is)
EFFECTS: dict[str, tuple[dict[str, Any], str]] = {
    "none": ({}, "no hidden effect"),
    "pressure-gain": ({"p1a": {"gain": 0.03}}, "a +3 % gain error of the lift cylinders' piston-side transducer p1a"),
    "pressure-offset": ({"p1a": {"offset": 5.0}}, "a 5 bar zero error of p1a (the transducers' accuracy is 4 bar)"),
    "angle-offset": ({"theta1": {"offset": 1.0}}, "a 1 deg zero error of the boom angle sensor"),
    "angle-gain": ({"theta1": {"gain": 0.01}}, "a +1 % gain error of the boom angle sensor"),
    "time-delay": ({"p1a": {"delay_s": 0.05}, "p1b": {"delay_s": 0.05}}, "50 ms of transport delay on the lift pressures"),
}
# a transducer gain error: the firmware's friction model has no term for it (its pressure
# friction and force bias absorb only part), so its online error is well above the floor
DEFAULT_EFFECT = "pressure-gain"
ONLINE = ("payload_est_kg", "payload_std_kg", "payload_valid")


@dataclass
class SilPlan:
    loader: str = "RL-80"
    implement: str = "bucket-200"
    effect: str = DEFAULT_EFFECT
    machine: int | None = None
    seed: int = 0
    calibration_payloads: tuple = ("empty", "half", "full")
    calibration_speeds: tuple = ("slow", "fast")
    test_payloads: tuple = (0.3, 0.6, 0.9)  # fractions of full scale
    test_lifts: tuple = ("lift-slow", "lift-medium", "lift-fast")
    discover: bool = True
    method: str = DEFAULT_METHOD  # payload.rls's method on the SIL machine (the baseline): its default unless named
    notes: list[str] = field(default_factory=list)


def check_method(name: str) -> str:
    from felfw.estimation.methods import METHODS

    if name not in METHODS:
        raise UserError(f"--model {name}: with --sil, the firmware's payload method: one of {', '.join(METHODS)} "
                        "(families are not declared there: the SIL finds them)")
    return name


def check_effect(name: str) -> str:
    if name not in EFFECTS:
        raise UserError(f"--effects {name}: unknown hidden effect; one of {', '.join(EFFECTS)}")
    return name


def _scenario_file(folder: Path, name: str, sensors: dict[str, Any]) -> str:
    """A library scenario with the hidden sensor errors added (the library's own when none)."""
    if not sensors:
        return name
    from sim.scenario import SCENARIO_DIR

    doc = yaml.safe_load((SCENARIO_DIR / f"{name}.yaml").read_text())
    doc["sensors"] = sensors
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return str(path)


def _with_scenarios(runs, folder: Path, sensors: dict[str, Any], prefix: str):
    """The runs on the scenarios with the hidden effect, each named after its library scenario."""
    folder.mkdir(parents=True, exist_ok=True)
    return [replace(r, scenario=_scenario_file(folder, r.scenario, sensors), file=f"{prefix}-{i:02d}-{r.scenario}-{r.payload}.csv")
            for i, r in enumerate(runs)]


def _firmware(name: str, calibration_file: Path, method: str) -> dict[str, Any]:
    from sim.runs import MANUAL

    return {**MANUAL, name: {"type": "payload.rls", "params": {"calibration_file": str(calibration_file), "method": method}}}


def _weigh(plan: SilPlan, specs, controllers, seed: int, dealer: dict | None, full_scale_kg: float):
    """The test lifts with the firmware in the loop: each run as the firmware logs it and
    payload.rls's online figure (the last trusted estimate against the simulator's payload)."""
    from felfw.cli.demo import payload_figures
    from felfw.estimation.offline import summarise
    from sim.batch import run_job
    from sim.recorder import COLUMNS, recording_job, run_from_result

    runs, per_run = [], []
    for i, spec in enumerate(specs):
        job = recording_job(plan.loader, plan.implement, spec, seed + i, "scenario", None, controllers, machine=plan.machine,
                            record=(*COLUMNS, *ONLINE))
        res = run_job(job, dealer)
        run = run_from_result(res)
        fig = payload_figures(res.t, res.trace, full_scale_kg)  # an untrusted lift has no number: it is counted, not scored
        if not fig["trusted"]:
            fig.update(_last_untrusted(res.trace, full_scale_kg))
        runs.append(replace(run, data={k: run.data[k] for k in ("t", *COLUMNS)}))
        per_run.append({"file": run.file, "scenario": Path(spec.scenario).stem, "seed": job.seed, **fig})
    s = summarise([r["error_fs_pct"] for r in per_run if r["trusted"]])
    return runs, {"max_error_fs_pct": s.get("max_error_fs_pct"), "rms_error_fs_pct": s.get("rms_error_fs_pct"),
                  "trusted_lifts": s["n"], "untrusted_lifts": len(per_run) - s["n"], "per_run": per_run}


def _last_untrusted(trace: dict, full_scale_kg: float) -> dict:
    """What payload.rls showed last on a lift it never trusted, and why: its std against the
    trust bound (OnlineSettings.max_std_fs_pct). Reported, never scored."""
    from felfw.estimation.online import OnlineSettings

    est, std = trace["payload_est_kg"], trace["payload_std_kg"]
    ok = np.flatnonzero(np.isfinite(est) & np.isfinite(std))
    if not ok.size:
        return {"last_estimate_kg": None}
    i = int(ok[-1])
    return {"last_estimate_kg": round(float(est[i]), 1), "last_std_kg": round(float(std[i]), 1),
            "trust_bound_std_kg": round(OnlineSettings().max_std_fs_pct / 100.0 * full_scale_kg, 1)}


# the families the drivers apply from the calibration section (felfw.drivers.calibration): on
# deployment they leave the model file, so each correction is applied once
LAYER_FAMILIES = ("angle_offset", "angle_gain", "pressure_gain", "pressure_offset", "time_delay")
PA_PER_BAR = 1e5
LIFT_PRESSURES = ("p1a", "p1b", "p2a", "p2b")  # what a negative pressure lag delays (the cylinder pressures)


def _compose(layer: dict, signal: str, unit: str, gain: float, offset_si: float, dealer: dict, si: float) -> None:
    """corrected = gain x reading + offset on top of the dealer's reading = dg x raw + do: the
    layer's gain x dg and gain x do + offset (offset in SI; the key in its unit)."""
    dg, do = float(dealer.get(f"{signal}_gain", 1.0)), float(dealer.get(f"{signal}_offset_{unit}", 0.0)) * si
    layer[f"{signal}_gain"] = round(gain * dg, 6)
    layer[f"{signal}_offset_{unit}"] = round((gain * do + offset_si) / si, 4)


def _piston_area_m2(model_doc: dict) -> float:
    """The lift cylinders' piston area the model's force bias is in (the nominal config's: the
    firmware's model divides by it)."""
    from felfw.config import load_config
    from felfw.estimation.regressors import PayloadRegressors

    m = model_doc["machine"]
    return PayloadRegressors.from_config(load_config(m["loader"], m["implement"])).lift.area_a


def calibration_layer(model_doc: dict, dealer: dict | None = None) -> tuple[dict[str, float], dict[str, float]]:
    """The sensor corrections the machine config's calibration section holds (felfw.drivers.
    calibration: corrected = gain x raw + offset, then a channel's delay), on top of the dealer's
    calibration the runs were recorded through, and those it cannot hold (left to the model file).

    Each family's sign convention (felfw.estimation.identified):
    - angle_gain g, angle_offset d: the sensor reads (1 + g) theta, then + d: theta = (reading - d) / (1 + g),
      composed in the model's order;
    - pressure_gain b (p1a_gain_error, p1b_gain_error): the torque column l' F on the measured force, so the
      model's torque is y - b l' F = l' A (1 - b) p: the true pressure is (1 - b) x reading (a reading
      (1 + g) x truth gives b = g / (1 + g));
    - pressure_offset F0 (lift_force_bias_N): the torque column l', so the true piston-side pressure is
      reading - F0 / A1a. The family cannot tell a p1a zero from a p1b one (both are a constant
      cylinder force); its bound and name are the piston side's, so it goes to p1a;
    - time_delay tau (pressure_lag_s): the model reads the angles tau later; a late channel cannot be
      advanced, so tau > 0 delays theta1 and theta2 by tau, tau < 0 the cylinder pressures by -tau.
    """
    values = {p["name"]: float(p["value"]) for p in model_doc.get("parameters", [])}
    families = [e["family"] for e in model_doc.get("effects", [])]
    left = dict(model_doc.get("sensor_corrections") or {})
    dealer = dealer or {}
    layer: dict[str, float] = {}
    for k in (1, 2):
        gain, offset = 1.0, 0.0  # the model's correction as theta = gain x reading + offset [rad]
        found = False
        for fam in families:  # in the model's order (felfw.estimation.identified corrected)
            if fam == "angle_offset":  # theta - d
                offset -= values[f"theta{k}_offset_rad"]
                left.pop(f"theta{k}_offset_rad", None)
                found = True
            elif fam == "angle_gain":  # theta / (1 + g)
                g = 1.0 + values[f"theta{k}_gain_error"]
                gain, offset = gain / g, offset / g
                left.pop(f"theta{k}_gain_error", None)
                found = True
        if found:
            _compose(layer, f"theta{k}", "deg", gain, offset, dealer, math.pi / 180.0)
    # the two column families add in the torque: p = (1 - b) reading - F0 / A
    pressure = {c: [1.0, 0.0] for c in ("p1a", "p1b")}
    if "pressure_gain" in families:
        for c in pressure:
            pressure[c][0] = 1.0 - values[f"{c}_gain_error"]
            left.pop(f"{c}_gain_error", None)
    if "pressure_offset" in families:
        pressure["p1a"][1] = -values["lift_force_bias_N"] / _piston_area_m2(model_doc)
    for c, (gain, offset) in pressure.items():
        if (gain, offset) != (1.0, 0.0):  # a held parameter (zero) leaves its transducer as the dealer left it
            _compose(layer, c, "bar", gain, offset, dealer, PA_PER_BAR)
    if "time_delay" in families:
        lag = values["pressure_lag_s"]
        for c in (("theta1", "theta2") if lag > 0 else LIFT_PRESSURES):
            layer[f"{c}_delay_s"] = round(float(dealer.get(f"{c}_delay_s", 0.0)) + abs(lag), 4)
        left.pop("pressure_lag_s", None)
    return layer, left


def check_layer(layer: dict, where: str = "deploy.yaml") -> None:
    """The layer as the machine config's schema reads it: a correction outside the calibration
    section's range (a dealer's on top of the model's) is one line, not a layer the firmware refuses at start."""
    from pydantic import ValidationError

    from felfw.config.schema import CalibrationSection

    try:
        CalibrationSection(**layer)
    except ValidationError as exc:
        e = exc.errors()[0]
        key = ".".join(str(x) for x in e["loc"])
        raise UserError(f"{where}: calibration.{key} = {layer.get(key)}: {e['msg'].removeprefix('Value error, ')}") from None


def through_layer(model_doc: dict, dealer: dict | None, where: str = "deploy.yaml") -> tuple[dict, dict, dict]:
    """A deployed model split for the firmware: (the calibration layer for the drivers, checked
    against the schema; the corrections it cannot hold, left to the model file; the model file
    without what the layer holds), so each correction is applied once."""
    layer, left = calibration_layer(model_doc, dealer)
    check_layer(layer, where)
    return layer, left, deployed_model(model_doc, layer)


def machine_layer(method: str, calibration_file: Path | str, layer: dict) -> dict:
    """The machine config layer that deploys a payload model (`-c FILE`): payload.rls runs it,
    and the drivers apply the sensor corrections of its calibration section."""
    doc: dict[str, Any] = {"plugins": {"payload": {"type": "payload.rls",
                                                   "params": {"method": method, "calibration_file": str(calibration_file)}}}}
    if layer:
        doc["calibration"] = dict(layer)
    return doc


def deployed_model(model_doc: dict, layer: dict) -> dict:
    """The model file deployed with the calibration layer: the families the drivers now apply
    (LAYER_FAMILIES found in the model) taken out with their parameters and covariance, so the
    firmware applies each correction once, in the drivers. The rest (the declared model, the
    column effects, a slope, discovered terms) is the identified model unchanged."""
    if not layer:
        return model_doc
    moved = [e for e in model_doc.get("effects", []) if e["family"] in LAYER_FAMILIES]
    gone = {p for e in moved for p in e["parameters"]}
    keep = [i for i, p in enumerate(model_doc["parameters"]) if p["name"] not in gone]
    cov = model_doc["covariance"]
    out = dict(model_doc)
    out["effects"] = [e for e in model_doc["effects"] if e not in moved]
    out["parameters"] = [model_doc["parameters"][i] for i in keep]
    out["covariance"] = [[cov[i][j] for j in keep] for i in keep]
    out["sensor_corrections"] = {k: v for k, v in (model_doc.get("sensor_corrections") or {}).items() if k not in gone}
    out["applied_by_the_drivers"] = {"families": [e["family"] for e in moved], "calibration": dict(layer)}
    return out


def run_sil(plan: SilPlan, out: Path, progress=None) -> dict[str, Any]:
    """The whole demonstration; writes its files under out (a folder) and returns the report."""
    from felfw.config import load_config
    from felfw.dataset import write_dataset
    from felfw.estimation.calibration_file import write_calibration
    from felfw.estimation.identified_file import write_model
    from felfw.estimation.offline import calibrate_dataset
    from felfw.estimation.regressors import PayloadRegressors
    from felfw.identify.library import Limits
    from felfw.identify.pipeline import FirmwareModel, identify
    from sim.batch import dealer_calibration
    from sim.recorder import RunSpec, record_runs, standard_runs, write_machine_truth

    say = progress or (lambda msg: None)
    sensors, what = EFFECTS[plan.effect]
    cfg = load_config(plan.loader, plan.implement)
    fs = cfg.full_scale_kg
    terms = PayloadRegressors.from_config(cfg)
    out.mkdir(parents=True, exist_ok=True)
    scen = out / "scenarios"
    dealer = dealer_calibration(plan.loader, plan.implement, plan.machine) if plan.machine else None

    say("recording the calibration runs")
    cal_specs = _with_scenarios(standard_runs(plan.calibration_payloads, test_payloads=(), calibration_speeds=plan.calibration_speeds),
                                scen, sensors, "cal")
    cal_runs = record_runs(plan.loader, plan.implement, cal_specs, seed=plan.seed, machine=plan.machine, calibration=dealer)
    cal_ds = write_dataset(out / "calibration-data", plan.loader, plan.implement, cal_runs,
                           meta={"generator": "felfw identify --sil", "effect": plan.effect, "machine": plan.machine})
    firmware_cal = out / "payload-calibration.yaml"
    calset = calibrate_dataset(cal_ds, terms, only=(plan.method,))
    write_calibration(firmware_cal, calset)

    def tests(seed0: int):
        return _with_scenarios([RunSpec(plan.test_lifts[i % len(plan.test_lifts)], round(p * fs, 1), "test", seed=seed0 + i)
                                for i, p in enumerate(plan.test_payloads)], scen, sensors, f"test-s{seed0}")

    say("before: the firmware weighs the test lifts")
    before_runs, before = _weigh(plan, tests(plan.seed + 100), _firmware("payload", firmware_cal, plan.method), plan.seed + 100,
                                 dealer, fs)
    ds = write_dataset(out / "dataset", plan.loader, plan.implement, cal_runs + before_runs,
                       meta={"generator": "felfw identify --sil", "effect": plan.effect, "machine": plan.machine})
    if plan.machine is not None:
        write_machine_truth(out / "dataset", plan.loader, plan.implement, plan.machine, dealer)

    say("identifying the recorded runs")
    firmware = FirmwareModel(plan.method, calset, "payload.rls of the SIL firmware (calibrated on the calibration runs)",
                             str(firmware_cal))
    limits = Limits.from_config(cfg)
    ident = identify(ds, terms, None, firmware, limits, discover=plan.discover)
    doc = ident.model_document(str(out / "dataset"))
    model_file = write_model(out / "model.yaml", doc)
    deployed = ident.deployed
    if deployed["deployed"]:
        layer, left_out, deployed_doc = through_layer(doc, dealer)
        # the corrections the layer holds leave the deployed model file: each is applied once, by the drivers
        deployed_file = write_model(out / "deployed-model.yaml", deployed_doc) if layer else model_file
        firmware_after = (IDENTIFIED, deployed_file)
    else:
        # nothing passed the nested check of the choice: the firmware keeps its own model and calibration
        layer, left_out = {}, {}
        firmware_after = (plan.method, firmware_cal)
        plan.notes.append(f"not deployed: {deployed['why']}; payload.rls keeps method {plan.method} with {firmware_cal.name}")
    deploy = machine_layer(firmware_after[0], firmware_after[1], layer)
    deploy_file = out / "deploy.yaml"
    deploy_file.write_text(yaml.safe_dump(deploy, sort_keys=False))
    # the after runs' drivers apply what the machine's drivers would: the dealer's calibration with the layer over it
    drivers_after = {**(dealer or {}), **layer} if layer else dealer
    if layer:
        plan.notes.append(f"the calibration layer (deploy.yaml calibration:) is applied by the drivers in the after runs; "
                          f"{Path(firmware_after[1]).name} is model.yaml without what the layer holds, so each correction "
                          "is applied once")
    if layer and any(e["family"] == "pressure_offset" for e in doc["effects"]):
        plan.notes.append("pressure_offset's force bias goes to p1a_offset_bar: the family cannot tell a p1a zero from a p1b one")
    if left_out:
        plan.notes.append("sensor corrections the config's calibration section has no key for, applied by the model file only: "
                          + ", ".join(f"{k} = {v:.4g}" for k, v in left_out.items()))

    say("after: the firmware weighs fresh test lifts with the deployed model")
    _, after = _weigh(plan, tests(plan.seed + 200), _firmware("payload", firmware_after[1], firmware_after[0]), plan.seed + 200,
                      drivers_after, fs)
    if deployed["deployed"]:
        # the firmware's own model on the same fresh lifts: before and after differ in their lifts
        # (other seeds, their own payload COG draws), this one only in the model
        say("the firmware's own model on the same fresh lifts")
        _, same = _weigh(plan, tests(plan.seed + 200), _firmware("payload", firmware_cal, plan.method), plan.seed + 200, dealer, fs)
    else:
        same = after  # the same model on the same lifts
    if after["untrusted_lifts"]:
        plan.notes.append(f"after: payload.rls trusted {after['trusted_lifts']} of {len(after['per_run'])} test lifts; the others "
                          "are not scored (per_run: last_estimate_kg, last_std_kg against trust_bound_std_kg: the deployed "
                          "model's parameter uncertainty can keep the online std above the trust bound)")
    r = ident.as_dict()
    return {
        "machine": {"loader": plan.loader, "implement": plan.implement, "fleet_machine": plan.machine,
                    "full_scale_kg": fs, "dealer_calibration": bool(dealer)},
        "effect": {"name": plan.effect, "what": what, "sensors": sensors,
                   **({"fleet": f"machine {plan.machine} of sim.machine's fleet"} if plan.machine else {})},
        "before": {"model": f"{plan.method} (payload.rls)", **before},
        "after": {"model": (f"identified (payload.rls, {r['after']['model']})" if deployed["deployed"]
                            else f"{plan.method} (payload.rls, the firmware's own: nothing deployed)"), **after},
        "after_firmware": {"model": f"{plan.method} (payload.rls) on the after lifts", **same},
        "deployed": deployed["deployed"],
        "deployed_why": deployed["why"],
        "improvement_factor": (round(before["max_error_fs_pct"] / after["max_error_fs_pct"], 2)
                               if before["max_error_fs_pct"] and after["max_error_fs_pct"] else None),
        "model": {"verdict": r["verdict"], "selected": r["selected"], "found": r["found"],
                  "nested": r["nested"], "added": r["added"], "unexplained": r["unexplained"],
                  "held_out": r["after"]["held_out"], "out_of_bounds": r["after"]["out_of_bounds"], "set_aside": r["out_of_bounds"],
                  "held": r["held"], "calibration_layer": layer, "not_in_calibration_layer": left_out,
                  "offline": {"before_max_error_fs_pct": r["baseline"].get("max_error_fs_pct"),
                              "after_max_error_fs_pct": r["after"].get("max_error_fs_pct")}},
        "files": {"calibration_data": str(out / "calibration-data"), "dataset": str(out / "dataset"),
                  "firmware_calibration": str(firmware_cal), "model": str(model_file),
                  "deployed_model": str(firmware_after[1]), "deploy_config": str(deploy_file),
                  "scenarios": str(scen)},
        "notes": plan.notes + list(r["notes"]),
    }
