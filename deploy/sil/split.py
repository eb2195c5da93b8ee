"""A scenario split across the rig's hosts (deploy/sil/rig.py), and its network faults.

lockstep_run: the standard firmware (`felfw sil firmware`, machines/firmware.yaml with
sim.remote in lockstep instead of the in-process plant) on the fw host, the
plant (`felfw sil plant --lockstep`) on the plant host, the logger (`felfw log record`) on the
tools host, all clients of the router; then the same scenario in-process (the `sim` layer,
as `felfw run --sim`) and a bit-for-bit comparison of every signal the two firmwares computed.

link_fault_run: the plant on the wall clock (`--realtime`), the same firmware on the wall clock
with sim.remote realtime; the plant's link is cut and restored. From the
firmware's own trace (values, validity, stamps per tick): the time from the last fresh
joystick sample to the neutral command (the safe state, bounded by the joystick timeout),
that no tick of the cut commands motion, and the time from the restore to the first tick
driven again by a fresh joystick sample (the driver re-engaging).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import yaml

MACHINE = "sil"


def _compare_module():
    from felfw.cli.sil import deploy_module

    return deploy_module("sil/compare.py")


def _felfw(rig, *args) -> list[str]:
    return [rig.python, "-m", "felfw.cli.main", *map(str, args)]


def firmware_layer(rig, path: Path, mode: str, remote_timeout_s: float, joystick_timeout_s: float = 0.1,
                   sensor_timeout_s: float = 0.05) -> Path:
    """The firmware of a split run: the standard firmware (machines/firmware.yaml: flow-limited boom,
    gamma, ESL, sensor watchdog) fed by the remote plant instead of the in-process one."""
    plugins = {"remote": {"type": "sim.remote", "params": {"mode": mode, "truth": True, "timeout_s": remote_timeout_s}},
               "flow_limit": {"params": {"joystick_timeout_s": joystick_timeout_s}},
               "watchdog": {"params": {"timeout_s": sensor_timeout_s}}}
    if mode == "lockstep":
        plugins["remote_cmd"] = {"type": "sim.remote_cmd", "params": {"mode": mode, "timeout_s": remote_timeout_s}}
    path.write_text(yaml.safe_dump({"extends": ["firmware"], "machine": {"name": MACHINE},
                                    "bus": {"config_file": str(rig.config("firmware"))}, "plugins": plugins}))
    return path


def reference_run(loader: str, implement: str, scenario: str, seed: int, payload: str | None, duration_s: float,
                  joystick_timeout_s: float = 0.1, sensor_timeout_s: float = 0.05) -> dict[str, np.ndarray]:
    """The same scenario with the plant in-process: the `sim` layer, as `felfw run --sim` runs it."""
    from felfw.config import load_config
    from felfw.runtime import run_stepped

    params = {"scenario": scenario, "seed": seed, **({"payload": payload} if payload else {})}
    cfg = load_config(loader, implement, files=["sim"], overrides={
        "machine": {"name": MACHINE}, "bus": {"enabled": False},
        "plugins": {"plant": {"params": params}, "flow_limit": {"params": {"joystick_timeout_s": joystick_timeout_s}},
                    "watchdog": {"params": {"timeout_s": sensor_timeout_s}}}})
    result = run_stepped(cfg, duration_s, record=["*"])
    return {"t": result.t, **result.trace}


def _plant_cmd(rig, loader, implement, scenario, seed, payload, mode, extra=()) -> list[str]:
    cmd = _felfw(rig, "sil", "plant", "-l", loader, "-i", implement, "--zenoh-config", rig.config("plant"),
                 "-s", scenario, "--seed", seed, f"--{mode}", "--json", *extra)
    if payload:
        cmd += ["--payload", payload]
    # the plant's machine name must be the firmware's: a layer with just that
    layer = rig.workdir / "plant.yaml"
    layer.write_text(yaml.safe_dump({"machine": {"name": MACHINE}}))
    return cmd + ["-c", str(layer)]


def _log_info(rig, log: Path) -> dict:
    proc = rig.run("tools", _felfw(rig, "log", "info", log, "--json"), timeout=120)
    return json.loads(proc.stdout) if proc.returncode == 0 and proc.stdout.strip() else {"error": proc.stderr.strip()}


def lockstep_run(rig, scenario: str = "lower-pulsed", duration_s: float = 5.0, seed: int = 3, payload: str | None = "half",
                 loader: str = "RL-80", implement: str = "bucket-200") -> dict:
    work = rig.workdir / f"lockstep-{scenario}"
    work.mkdir(parents=True, exist_ok=True)
    layer = firmware_layer(rig, work / "firmware.yaml", "lockstep", remote_timeout_s=30.0)
    log = work / "tools.mcap"
    trace_path = work / "firmware.npz"
    # Start order matters: the plant puts tick 0 once *a* subscriber matches its tick key, so it
    # must start after the firmware subscribed, or the logger's fel/sil/** alone would let it
    # send tick 0 into the void. Logger and firmware first (the firmware's liveliness token
    # comes just before sim.remote subscribes), then the plant.
    logger = rig.spawn("tools", _felfw(rig, "log", "record", log, "--machine", MACHINE,
                                       "--zenoh-config", rig.config("logger")))
    wall0 = time.perf_counter()
    firmware = rig.spawn("fw", _felfw(rig, "sil", "firmware", trace_path, "-l", loader, "-i", implement,
                                      "-c", layer, "-d", duration_s, "--json"))
    alive = rig.probe("tools", "wait", rig.config("tool"), f"fel/{MACHINE}/alive/remote", "--timeout", 60, "--liveliness")
    time.sleep(0.5)
    plant = rig.spawn("plant", _plant_cmd(rig, loader, implement, scenario, seed, payload, "lockstep", ("--timeout", 30)))
    fw_report = rig.result(firmware, timeout=600)
    wall = time.perf_counter() - wall0
    plant_report = rig.result(plant, timeout=120)
    time.sleep(0.5)  # the last samples reach the logger before it stops
    rig._terminate(logger)
    split = _compare_module().load_trace(trace_path)
    reference = reference_run(loader, implement, scenario, seed, payload, duration_s)
    comparison = _compare_module().compare_traces(reference, split)
    info = _log_info(rig, log)
    return {"ok": comparison["identical"] and not fw_report["faults"], "scenario": scenario, "duration_s": duration_s,
            "wall_s": round(wall, 3), "ticks": fw_report["ticks"], "plant": {k: plant_report.get(k) for k in
                                                                              ("ticks", "stopped_by", "realtime_factor")},
            "firmware_faults": fw_report["faults"], "comparison": comparison, "logger": _log_summary(info),
            "firmware_alive_before_plant": alive["arrived"]}


def _log_summary(info: dict) -> dict:
    if "error" in info:
        return info
    keep = ("messages", "lost", "channels", "signals")
    return {k: (len(v) if isinstance(v, (list, dict)) else v) for k, v in info.items() if k in keep}


def link_fault_run(rig, scenario: str = "lift-slow", cut_s: float = 2.0, duration_s: float = 9.0,
                   joystick_timeout_s: float = 0.1, sensor_timeout_s: float = 0.05, loader: str = "RL-80",
                   implement: str = "bucket-200") -> dict:
    work = rig.workdir / f"fault-{scenario}"
    work.mkdir(parents=True, exist_ok=True)
    layer = firmware_layer(rig, work / "firmware.yaml", "realtime", remote_timeout_s=1.0,
                           joystick_timeout_s=joystick_timeout_s, sensor_timeout_s=sensor_timeout_s)
    trace_path = work / "firmware.npz"
    firmware = rig.spawn("fw", _felfw(rig, "sil", "firmware", trace_path, "-l", loader, "-i", implement, "-c", layer,
                                      "-d", duration_s, "--realtime", "--json"))
    plant = rig.spawn("plant", _plant_cmd(rig, loader, implement, scenario, 0, None, "realtime",
                                          ("--duration", duration_s + 5.0)))
    # cut while the driver lifts: once the firmware commands the lift section, plus a second
    lifting = rig.probe("tools", "wait", rig.config("tool"), f"fel/{MACHINE}/cmd/u1", "--timeout", 60, "--above", 0.1)
    time.sleep(1.0)
    rig.cut("plant")
    time.sleep(cut_s)
    rig.restore("plant")
    fw_report = rig.result(firmware, timeout=120)
    plant.terminate()
    return {**analyse_link_fault(trace_path, joystick_timeout_s, sensor_timeout_s), "cut_s": cut_s,
            "lifting_before_cut": lifting["arrived"],
            "sensor_faults": sorted({f["code"] for f in fw_report["faults"]})}


def _longest_run(mask: np.ndarray) -> tuple[int, int] | None:
    """[start, end) of the longest run of True in mask."""
    best, start = None, None
    for i, m in enumerate(np.append(mask, False)):
        if m and start is None:
            start = i
        elif not m and start is not None:
            if best is None or i - start > best[1] - best[0]:
                best = (start, i)
            start = None
    return best


def analyse_link_fault(trace_path: Path, joystick_timeout_s: float, sensor_timeout_s: float) -> dict:
    """Safe state and recovery from the firmware's own trace (its tick clock, not the wall)."""
    compare = _compare_module()
    value, valid, stamp = (compare.load_trace(trace_path, part) for part in ("sig", "valid", "stamp"))
    t = value["t"]
    dt = float(np.median(np.diff(t)))
    # the outage as the firmware saw it: the longest run of ticks without a fresh boom angle
    # (theta1 comes at the loop rate, so any tick without a new sample is a missing one)
    outage = _longest_run(stamp["theta1"] < t - dt / 2)
    if outage is None:
        return {"ok": False, "error": "the firmware never missed a theta1 sample: the cut did not reach it"}
    a, b = outage
    u1, joy_age = value["u1"], t - stamp["joy_boom"]
    last_joystick = float(stamp["joy_boom"][a - 1])
    last_angle = float(stamp["theta1"][a - 1])
    neutral = np.flatnonzero(u1[a:b] == 0.0)
    t_neutral = float(t[a + neutral[0]]) if neutral.size else float("nan")
    flag = value["safety_esl_ok"]
    tripped = np.flatnonzero(flag[a:b] == 0.0)
    t_tripped = float(t[a + tripped[0]]) if tripped.size else float("nan")
    on_stale = int(np.count_nonzero((u1[a:b] != 0.0) & (joy_age[a:b] > joystick_timeout_s)))
    # the tilt section: the ESL must not act on angles older than the sensor timeout either
    angle_age = t - stamp["theta1"]
    tilt_on_stale = int(np.count_nonzero((value["u2"][a:b] != 0.0) & (angle_age[a:b] > sensor_timeout_s + dt)))
    # ... nor the watchdog call them healthy: its flag up on a tick whose angle is older than its
    # timeout (+ the tick it runs in) is a late detection, however many ticks the clock skipped
    flag_on_stale = int(np.count_nonzero((value["safety_esl_ok"][a:b] == 1.0) & (angle_age[a:b] > sensor_timeout_s + dt)))
    # recovery: fresh joystick samples drive the lift section again, and the watchdog clears
    driven = np.flatnonzero((joy_age[b:] <= dt / 2) & (u1[b:] != 0.0))
    t_driven = float(t[b + driven[0]]) if driven.size else float("nan")
    follows = bool(driven.size) and bool(np.all(u1[b + driven] == np.clip(value["joy_boom"][b + driven], -1, 1)))
    healthy = np.flatnonzero(flag[b:] == 1.0)
    t_healthy = float(t[b + healthy[0]]) if healthy.size else float("nan")
    safe_latency = t_neutral - last_joystick
    detect_latency = t_tripped - last_angle
    # the tick before each: a loaded machine's wall clock skips ticks (counted as overruns), and
    # the first tick that can see a sample older than its timeout is then more than dt after
    # the one before; the bound is timeout + that interval, which is dt when no tick was skipped
    neutral_gap = float(t[a + neutral[0]] - t[a + neutral[0] - 1]) if neutral.size else float("nan")
    tripped_gap = float(t[a + tripped[0]] - t[a + tripped[0] - 1]) if tripped.size else float("nan")
    lifting = bool(a > 0 and u1[a - 1] > 0)
    ok = (lifting and safe_latency <= joystick_timeout_s + neutral_gap + 1e-9
          and detect_latency <= sensor_timeout_s + tripped_gap + 1e-9
          and on_stale == 0 and tilt_on_stale == 0 and flag_on_stale == 0 and follows and np.isfinite(t_healthy))
    return {
        "ok": bool(ok), "tick_s": round(dt, 6), "outage_s": [round(float(t[a]), 3), round(float(t[b - 1]), 3)],
        "u1_before_cut": float(u1[a - 1]) if a > 0 else None,
        "last_joystick_sample_s": round(last_joystick, 3), "neutral_at_s": round(t_neutral, 3),
        "safe_latency_s": round(safe_latency, 4), "joystick_timeout_s": joystick_timeout_s,
        "tick_interval_at_neutral_s": round(neutral_gap, 6),
        "stale_detected_at_s": round(t_tripped, 3), "detect_latency_s": round(detect_latency, 4),
        "tick_interval_at_detection_s": round(tripped_gap, 6),
        "sensor_timeout_s": sensor_timeout_s, "ticks_commanding_on_stale_data": on_stale,
        "ticks_tilting_on_stale_angles": tilt_on_stale, "ticks_flagged_healthy_on_stale_angles": flag_on_stale,
        "reengaged_at_s": round(t_driven, 3), "u1_follows_joystick_after": follows,
        "watchdog_healthy_again_at_s": round(t_healthy, 3),
    }
