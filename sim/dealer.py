"""What a dealer measures on one machine before it goes to the customer, done on that machine's
own simulated runs with the firmware's own procedures (issue 14): never the machine's truth.

- the IMU zero: parked on the dealer's floor (level within sim/spreads.yaml dealer.floor_tilt_deg),
  the mean pitch and roll readings become the mounting offsets the IMU reader subtracts;
- the angle sensors' gains, two-point against the dealer's digital inclinometer laid on the
  boom and on the implement at two standstills of the sweep each (end stop to end stop; the
  instrument's reading error from sim/spreads.yaml dealer.inclinometer_accuracy_deg);
- the valve paths' flow gains (felfw.control.valve_flow_calibration): how far the boom lifted
  and lowered and the tool tilted in and out over the sweep's steady stretches against what
  the valve model says with the nominal coefficients, for ESL's boom-rate feed-forward and
  valve map and the flow limiter's supply estimate;
- the tilt section's dead zone from two slow ramps of the tilt lever at the end of the sweep
  (felfw.control.valve_flow_calibration.dead_zone_edge), for ESL's dead-zone compensation;
- the sensor calibration of eq. 6.1 (felfw.estimation.sensor_calibration) from the sweep of
  sim/scenarios/sensor-sweep.yaml, on the gain-corrected angles: the angle offsets and the
  extension gain and bias, with the nominal geometry (the machine's own pins are unknown to
  the dealer).

sensor_calibration(loader, implement, k) -> the calibration the sensor drivers apply on machine k
(the config's calibration keys plus pitch_offset_deg, roll_offset_deg).

The payload calibration (payload_runs) is felfw.estimation.offline.calibrate_dataset on the
machine's own calibration runs: a lift and a lowering per known load (empty, half, full) at the
three lever speeds of the scenario library (slow, medium, fast), with the firmware's ESL on, the
tool held level, curled in 15 deg or tipped forward 5 deg (PAYLOAD_TOOL_ANGLES; 5, not more: lowering
from 120 deg, the RL-60 pallet fork tipped 10 deg would start beyond its -38 deg tool stop).
Three speeds, because seal friction is not one Coulomb level (the moment method's Stribeck
column is fitted only when the lifts span speeds; at one speed its fleet p95 was 3.7 % FS on
RL-80, docs/simulator.md). ESL on, because the firmware weighs with ESL moving the tilt: with
the tool still on the boom (a manual calibration) the tilt joint never leaves its static band,
its friction columns are zero and the moment method's tilt friction is left undetermined.
Three tool angles, because under ESL at one tool angle theta2 is a function of theta1, so the
tilt's columns are confounded with the boom's: calibrated level, the moment method read the
demo's full bucket, lifted curled in 15 deg, from 1131 to 1246 kg over the lift (friction:
1201-1203), calibrated with these angles 1197-1204.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

SWEEP = "sensor-sweep"
IMU_ZERO_S = 1.0  # the standstill at the start of the sweep where the IMU is zeroed
PAYLOAD_SPEEDS = ("slow", "medium", "fast")
PAYLOAD_LOADS = ("empty", "half", "full")
# The tool's world angle (deg) the driver sets before each of a load's lifts and lowerings, one
# Latin square: every load and every speed sees every angle (sim/scenarios/dealer/ holds the
# curled and tipped variants of the library's level runs)
PAYLOAD_TOOL_ANGLES = (("0", "+15", "-5"), ("+15", "-5", "0"), ("-5", "0", "+15"))


def _dealer_scenario(motion: str, speed: str, angle: str) -> str:
    return f"{motion}-{speed}" if angle == "0" else f"dealer/{motion}-{speed}-g{angle}"


def esl_controllers() -> dict[str, Any]:
    """The firmware's side of a dealer run with ESL on: ESL's proposed law on the tilt and the
    driver's boom lever through the flow limiter, as the standard firmware runs them, but with the
    flow limiter's follow margin off (follow_margin, LIVE, docs/safety.md): the margin slows a
    heavy load's lowering, and the payload fit was measured on lowerings at the lever's own speed."""
    from felfw.cli.esl import controller_plugins

    plugins = controller_plugins("proposed", flow_limit=True)
    plugins["flow_limit"]["params"] = {"follow_margin": 0.0}
    return plugins


def payload_runs(test_payloads=(), full_scale_kg: float = 1.0, esl: bool = True) -> list:
    """The dealer's payload calibration runs (module text), plus test lifts at fractions of full
    scale (sim.recorder.standard_runs' level lifts) when given."""
    from sim.recorder import RunSpec, standard_runs

    runs = [RunSpec(_dealer_scenario(motion, speed, angle), load, "calibration", esl=esl)
            for load, angles in zip(PAYLOAD_LOADS, PAYLOAD_TOOL_ANGLES)
            for speed, angle in zip(PAYLOAD_SPEEDS, angles) for motion in ("lift", "lower")]
    return runs + standard_runs((), test_payloads, full_scale_kg, esl=esl)


def sweep_readings(loader: str, implement: str, k: int, seed: int = 0, cfg=None) -> dict[str, np.ndarray]:
    """Machine k's raw readings (no calibration applied) over the sweep on the dealer's floor,
    the valves driven straight from the joystick (core.manual). Columns t, theta1, theta2, x1,
    x2, pitch, roll; NaN where a sensor sent nothing that tick. Plus boom_face, tool_face: the
    physical angles the dealer's inclinometer reads at the standstills (inclinometer_readings)."""
    from felfw.config import load_config
    from sim.machine import draw
    from sim.profiles import Constant
    from sim.session import SimSession

    cfg = cfg or load_config(loader, implement)
    machine = draw(loader, implement, k, cfg=cfg)
    s = SimSession(cfg, SWEEP, seed=seed, machine=machine, calibration={})
    floor_pitch, floor_roll = (math.radians(v) for v in machine.floor_tilt_deg)
    s.profiles.pitch, s.profiles.roll = Constant(floor_pitch), Constant(floor_roll)
    names = ("theta1", "theta2", "x1", "x2", "pitch", "roll", "p1a", "p1b", "rpm")
    n = int(round(s.scenario.duration_s * s.tick_hz))
    out = {c: np.full(n + 1, np.nan) for c in ("t", "u1", "u2", *names, *FACES)}
    s.start()
    joy = {"joy_boom": 0.0, "joy_tool": 0.0}
    for k_ in range(n + 1):
        if k_:
            s.tick(k_, joy["joy_boom"], joy["joy_tool"])
        joy.update({j: v for j, v in s.joystick.items() if j in joy})
        out["t"][k_] = s.t
        out["u1"][k_], out["u2"][k_] = joy["joy_boom"], joy["joy_tool"]  # the valves follow the levers
        # what the dealer's inclinometer would see laid on the boom's and the implement's faces:
        # their angle to gravity (the faces' own angle to the joint line is a constant: left out)
        out["boom_face"][k_] = s.truth["theta1"] + floor_pitch
        out["tool_face"][k_] = s.truth["theta1"] + s.truth["theta2"] + floor_pitch
        for c in names:
            v = s.readings.get(c)
            if v is not None:
                out[c][k_] = v
    return out


FACES = ("boom_face", "tool_face")
# Standstills of the sweep (sim/scenarios/sensor-sweep.yaml, valves neutral) where the dealer
# lays the inclinometer on the part; the first 0.2 s after the lever returns are left to settle.
GAIN_POSES = {"theta1": ((30.5, 31.0), (52.5, 53.0)),  # boom at its upper stop, then lowered to its lower stop
              "theta2": ((62.5, 63.0), (80.5, 81.0))}  # boom down: tool at its tilt-in stop, then its tilt-out stop
STILL_SPAN_RAD = math.radians(0.2)  # a pose whose raw angle moves more than this is no standstill


def _window(r: dict[str, np.ndarray], col: str, t0: float, t1: float) -> float:
    sel = (r["t"] >= t0) & (r["t"] <= t1) & np.isfinite(r[col])
    return float(np.mean(r[col][sel])) if sel.any() else math.nan


def angle_gains(r: dict[str, np.ndarray], reading_error) -> list:
    """The two-point angle gains (felfw.estimation.sensor_calibration.two_point_gain) from the
    sweep r: the raw angles' means at each pose, the inclinometer read once per pose (the
    physical face angle plus reading_error(pose name), rad). The tool's reference is the
    implement face (theta1 + theta2): the boom's calibrated change between its poses is taken out."""
    from felfw.errors import DataError
    from felfw.estimation.sensor_calibration import two_point_gain

    accuracy = reading_error.accuracy_rad
    out = []
    for joint, face in (("theta1", "boom_face"), ("theta2", "tool_face")):
        raw, ref, boom = [], [], []
        for n, (t0, t1) in enumerate(GAIN_POSES[joint]):
            sel = (r["t"] >= t0) & (r["t"] <= t1) & np.isfinite(r[joint])
            if sel.any() and float(np.ptp(r[joint][sel])) > STILL_SPAN_RAD:
                raise DataError(f"angle gain of {joint}: the joint moved {math.degrees(float(np.ptp(r[joint][sel]))):.2f} deg "
                                f"during the standstill at {t0:g}-{t1:g} s")
            raw.append(_window(r, joint, t0, t1))
            ref.append(_window(r, face, t0, t1) + reading_error(f"{joint}.{n}"))
            boom.append(_window(r, "theta1", t0, t1))
        if joint == "theta2":  # the implement face turns with the boom too
            d_boom = out[0].gain * (boom[1] - boom[0])
            ref[1] -= d_boom
        out.append(two_point_gain(joint, (raw[0], raw[1]), (ref[0], ref[1]), accuracy / math.sqrt(3.0)))
    return out


class InclinometerError:
    """The dealer's inclinometer on machine k: each reading off by a uniform draw within its
    accuracy (sim/spreads.yaml dealer.inclinometer_accuracy_deg), reproducible from the serial."""

    def __init__(self, loader: str, implement: str, k: int) -> None:
        from sim.machine import load_spreads

        self.key = (loader, implement, k)
        self.accuracy_rad = math.radians(load_spreads().dealer.inclinometer_accuracy_deg)

    def __call__(self, pose: str) -> float:
        from sim.machine import _rng, _uniform

        return _uniform(_rng(*self.key, f"dealer.inclinometer.{pose}"), self.accuracy_rad)


# The steady stretches of the sweep (lever held): boom lifting at +1.0 and lowering at -0.8,
# the tool in at +1.0 and out at -1.0 (the boom on its lower stop)
FLOW_STRETCHES = {"lifting": (1.8, 29.8), "lowering": (31.8, 51.8), "tilt_in": (53.8, 61.8), "tilt_out": (63.8, 79.8)}
STOP_CLEARANCE_RAD = math.radians(5.0)  # a stretch keeps this far from the joint's end stops
NO_CAVITATION_PA = 2e5  # the rod side above this all along the lowering: the supply fed it


def _stretch(r, angle, name, lo, hi) -> tuple[float, float]:
    t0, t1 = FLOW_STRETCHES[name]
    inside = (r["t"] >= t0) & (r["t"] <= t1) & (angle > lo + STOP_CLEARANCE_RAD) & (angle < hi - STOP_CLEARANCE_RAD)
    ts = r["t"][inside]
    return (float(ts[0]), float(ts[-1])) if ts.size else (t0, t1)


def flow_gains(r: dict[str, np.ndarray], cal: dict[str, float], model, stack) -> list:
    """The valve paths' flow gains (felfw.control.valve_flow_calibration) from the sweep r, on the
    angles as the firmware reads them after cal (the angle gains and offsets just measured)."""
    from felfw.control.lift_metering import LiftMetering
    from felfw.control.valve_flow_calibration import lift_model_rates, tilt_model_rate, travel_gain

    def angle(i):
        return cal.get(f"theta{i}_gain", 1.0) * r[f"theta{i}"] + math.radians(cal.get(f"theta{i}_offset_deg", 0.0))

    theta1, theta2 = angle("1"), angle("2")
    rpm = float(np.nanmedian(r["rpm"])) if np.isfinite(r["rpm"]).any() else math.nan
    q_pump = stack.pump_flow(rpm) if rpm == rpm else math.inf
    metering = LiftMetering.from_stack(stack, model.lift)
    drained, fed = lift_model_rates(metering, model.lift.lever, r["t"], theta1, r["u1"], r["p1a"], q_pump)
    out = []
    down = _stretch(r, theta1, "lowering", *model.boom_range)
    out.append(travel_gain("lift_a_to_tank_gain", r["t"], theta1, drained, down))
    sel = (r["t"] >= down[0]) & (r["t"] <= down[1]) & np.isfinite(r["p1b"])
    if sel.any() and float(np.min(r["p1b"][sel])) > NO_CAVITATION_PA:
        out.append(travel_gain("lift_supply_to_b_gain", r["t"], theta1, fed, down))
    up = _stretch(r, theta1, "lifting", *model.boom_range)
    sel = (r["t"] >= up[0]) & (r["t"] <= up[1])
    if not np.any(np.abs(fed[sel] * np.array([model.lift.lever(v) if v == v else np.nan for v in theta1[sel]]))
                  * metering.area_a >= 0.98 * q_pump):  # a pump-capped lift measures the pump
        out.append(travel_gain("lift_supply_to_a_gain", r["t"], theta1, fed, up))
    tilt = model.tilt
    rate2 = tilt_model_rate(stack.supply_to_a, stack.supply_to_b, stack.margin, tilt.area_a, tilt.area_b, tilt.lever,
                            stack.dead_zone, stack.spool_time_constant, r["t"], theta2, r["u2"])
    for name, key in (("tilt_in", "tilt_supply_to_a_gain"), ("tilt_out", "tilt_supply_to_b_gain")):
        out.append(travel_gain(key, r["t"], theta2, rate2, _stretch(r, theta2, name, *model.tool_range)))
    return out


# the slow ramps of the tilt lever at the end of the sweep (0.05 /s, the tool started mid-stroke): its dead zone
DEAD_ZONE_RAMPS = {"in": (94.0, 103.0), "out": (105.0, 114.0)}


def tilt_dead_zone(r: dict[str, np.ndarray], cal: dict[str, float], model, stack) -> dict[str, float]:
    """The tilt section's dead zone (felfw.control.valve_flow_calibration.dead_zone_edge) from
    the sweep's slow ramps, away from the tool's stops: calibration tilt_dead_zone_low/high."""
    from felfw.control.valve_flow_calibration import dead_zone_edge

    theta2 = cal.get("theta2_gain", 1.0) * r["theta2"] + math.radians(cal.get("theta2_offset_deg", 0.0))
    lo, hi = model.tool_range
    free = (theta2 > lo + STOP_CLEARANCE_RAD) & (theta2 < hi - STOP_CLEARANCE_RAD)
    out = {}
    for side, key in (("out", "tilt_dead_zone_low"), ("in", "tilt_dead_zone_high")):
        angle = np.where(free, theta2, np.nan)
        out[key] = round(dead_zone_edge(side, r["t"], angle, r["u2"], stack.spool_time_constant, DEAD_ZONE_RAMPS[side]), 5)
    return out


CACHE_ENV = "FELFW_DEALER_CACHE"


def _cache_path(loader: str, implement: str, k: int, seed: int):
    """Where FELFW_DEALER_CACHE keeps machine k's calibration: keyed by the sources that decide it
    (the spreads, the sweep, the machine model, the dealer, the plant kernel), so a change to any
    of them is a miss. The calibration is deterministic: a hit is exactly what the sweep gives."""
    import hashlib
    import os
    from pathlib import Path

    folder = os.environ.get(CACHE_ENV)
    if not folder:
        return None
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in ("spreads.yaml", "scenarios/sensor-sweep.yaml", "machine.py", "dealer.py", "kernel.py", "session.py", "sensors.py"):
        h.update((here / f).read_bytes())
    for f in ("estimation/sensor_calibration.py", "control/valve_flow_calibration.py", "control/lift_metering.py"):
        h.update((here.parent / "felfw" / f).read_bytes())
    return Path(folder) / f"{loader}+{implement}-m{k}-s{seed}-{h.hexdigest()[:16]}.json"


def sensor_calibration(loader: str, implement: str, k: int, seed: int = 0, cfg=None) -> dict[str, float]:
    """The dealer's calibration of machine k: eq. 6.1 for both joints and the IMU zero. With
    FELFW_DEALER_CACHE=DIR set, a campaign reuses a machine's calibration from an earlier one."""
    import json

    from felfw.config import load_config
    from felfw.estimation.sensor_calibration import calibrate_joint, calibration_layer
    from felfw.model import LoaderModel

    if k == 0:
        return {}
    cache = _cache_path(loader, implement, k, seed) if cfg is None else None
    if cache is not None and cache.is_file():
        return json.loads(cache.read_text())
    cfg = cfg or load_config(loader, implement)
    r = sweep_readings(loader, implement, k, seed, cfg)
    model = LoaderModel.from_config(cfg)  # the nominal geometry: the dealer does not know this machine's pins
    gains = angle_gains(r, InclinometerError(loader, implement, k))
    results = []
    for g, (joint, x, cyl) in zip(gains, (("theta1", "x1", model.lift), ("theta2", "x2", model.tilt))):
        ok = np.isfinite(r[joint]) & np.isfinite(r[x])
        results.append(calibrate_joint(cyl, joint, g.gain * r[joint][ok], r[x][ok]))  # eq. 6.1 on the gain-corrected angle
    still = r["t"] <= IMU_ZERO_S
    out: dict[str, Any] = dict(calibration_layer(results, gains))
    from felfw.control.operating_point import ValveStack

    stack = ValveStack.from_section(cfg.section_dict("hydraulics"))
    for g in flow_gains(r, out, model, stack):
        out[g.path] = round(g.gain, 6)
    out.update(tilt_dead_zone(r, out, model, stack))
    out["pitch_offset_deg"] = float(np.degrees(np.nanmean(r["pitch"][still])))
    out["roll_offset_deg"] = float(np.degrees(np.nanmean(r["roll"][still])))
    result = {k_: float(v) for k_, v in out.items()}
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(result))
        tmp.replace(cache)
    return result
