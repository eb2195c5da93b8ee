"""felfw bench: speed figures measured on this machine (docs/benchmarks.md)."""

from __future__ import annotations

import importlib.util
import os
import platform
import time
from pathlib import Path
from typing import Optional

import typer

from felfw.bus.session import free_port
from felfw.cli.common import JsonOpt, console, emit_json, progress, table
from felfw.errors import UserError

STEPS = ("core", "put", "firmware", "sim", "cli")
HELP_RUNS = 5


def bench_help(runs: int = HELP_RUNS) -> dict:
    """`felfw --help` in fresh interpreters, as the console script runs it: wall seconds of each
    run and its CPU (user + system from wait4: the load does not inflate it)."""
    import subprocess
    import sys

    walls, cpus = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-c", "from felfw.cli.main import main; main()", "--help"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        walls.append(time.perf_counter() - t0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            raise UserError(f"bench cli: felfw --help exited {proc.returncode}")
        cpus.append(usage.ru_utime + usage.ru_stime)
    walls.sort()
    return {"runs": runs, "wall_s": {"min": round(walls[0], 3), "median": round(walls[len(walls) // 2], 3),
                                     "max": round(walls[-1], 3)},
            "cpu_s_median": round(sorted(cpus)[len(cpus) // 2], 3)}


def trivial_config(n_plugins: int, rate_hz: float, port: int, machine: str | None = None):
    """n trivial plugins in a chain (a source, then passthroughs), every signal published."""
    from felfw.config import load_config

    plugins = {"p00": {"type": "core.constant", "params": {"signal": "s00", "value": 1.0, "amplitude": 0.5, "frequency_hz": 1.0}}}
    for i in range(1, n_plugins):
        plugins[f"p{i:02d}"] = {"type": "core.passthrough", "params": {"input": f"s{i - 1:02d}", "output": f"s{i:02d}", "gain": 1.0}}
    return load_config(overrides={"scheduler": {"rate_hz": rate_hz}, **({"machine": {"name": machine}} if machine else {}),
                                  "bus": {"listen": [f"tcp/127.0.0.1:{port}"]}, "plugins": plugins})


def bench_core(rate_hz: float, seconds: float, n_plugins: int = 20) -> dict:
    from felfw.runtime import run

    cfg = trivial_config(n_plugins, rate_hz, free_port())
    r = run(cfg, seconds, realtime=True, bus=True).report
    return {"rate_hz": rate_hz, "plugins": n_plugins, "signals_published": n_plugins, "seconds": seconds,
            "tick_us": r["tick_us"], "lateness_us": r["lateness_us"], "overruns": r["overruns"],
            "skipped_ticks": r["skipped_ticks"], "ticks": r["ticks"]}


def bench_put(n: int = 20000) -> dict:
    """Cost of publishing one 25-byte signal sample through a declared publisher."""
    import zenoh

    from felfw.bus.encoding import encode_signal, zenoh_encoding
    from felfw.bus.session import make_config, open_session

    session = open_session(make_config("peer", [f"tcp/127.0.0.1:{free_port()}"], []))
    try:
        pub = session.declare_publisher("fel/bench/sig/x", encoding=zenoh_encoding("signal"),
                                        congestion_control=zenoh.CongestionControl.DROP)
        payload = encode_signal(0.0, 1.0, 1, True)
        for _ in range(1000):
            pub.put(payload)
        t0 = time.perf_counter_ns()
        for i in range(n):
            pub.put(encode_signal(i * 0.01, 1.0, i, True))
        put_ns = (time.perf_counter_ns() - t0) / n
        t0 = time.perf_counter_ns()
        for i in range(n):
            encode_signal(i * 0.01, 1.0, i, True)
        enc_ns = (time.perf_counter_ns() - t0) / n
    finally:
        session.close()
    return {"samples": n, "put_with_encode_us": round(put_ns / 1000, 3), "encode_only_us": round(enc_ns / 1000, 3)}


def firmware_plugins() -> dict:
    """The standard firmware's plugins (deploy/machines/firmware.yaml): boom lever, gamma, ESL, watchdog."""
    from felfw.config.loader import layer_path, read_yaml

    return read_yaml(layer_path("machines", "firmware"))["plugins"]


def register(app: typer.Typer) -> None:
    @app.command("bench")
    def bench_cmd(seconds: float = typer.Option(3.0, "--seconds", help="wall seconds per core measurement"),
                  only: Optional[str] = typer.Option(None, "--only", help="core | put | sim | firmware | cli"),
                  firmware_seconds: float = typer.Option(30.0, "--firmware-seconds",
                                                         help="wall seconds of the 100 Hz firmware run (0: skip it)"),
                  khz_seconds: float = typer.Option(10.0, "--khz-seconds",
                                                    help="wall seconds of the 1 kHz firmware run (0: skip it)"),
                  profile: Optional[Path] = typer.Option(None, "--profile",
                                                         help="folder: py-spy samples the firmware runs (collapsed stacks)"),
                  json_out: bool = JsonOpt) -> None:
        """Measure the core's tick overhead, the cost of a put, the standard firmware against a replayed
        work cycle and (with the simulator) the real-time factor."""
        if only not in (None, *STEPS):
            raise UserError(f"--only {only}: expected one of {', '.join(STEPS)}")
        if firmware_seconds < 0 or khz_seconds < 0:
            raise UserError("--firmware-seconds and --khz-seconds: expected seconds >= 0")
        out: dict = {"machine": {"host": platform.node(), "python": platform.python_version(),
                                 "cpu": platform.processor() or platform.machine(), "cores": _cores()},
                     "date": time.strftime("%Y-%m-%d")}
        steps = [s for s in STEPS if only in (None, s)]
        out["load_avg_1min_at_start"] = round(os.getloadavg()[0], 2)
        with progress("benchmarking", enabled=not json_out) as bar:
            if "core" in steps:
                out["core_100hz"] = bench_core(100.0, seconds)
                bar(1, 5)
                out["core_1khz"] = bench_core(1000.0, seconds)
                from felfw.perf.fast_paths import bench_fast_paths

                out["fast_paths"] = bench_fast_paths()
                bar(2, 5)
            if "put" in steps:
                from felfw.perf.publish_bench import bench_publish_tick

                out["put"] = bench_put()
                out["publish_tick"] = bench_publish_tick()
                bar(3, 5)
            if "firmware" in steps and importlib.util.find_spec("sim.bench") is None:
                if only == "firmware":
                    raise UserError("bench firmware: needs the simulator (sim) to record the work cycle")
                steps.remove("firmware")  # an install without the simulator: the other parts still run
            if "firmware" in steps:
                from felfw.perf.firmware_bench import bench_firmware

                if profile is not None:
                    profile.mkdir(parents=True, exist_ok=True)
                out.update(bench_firmware(firmware_seconds, khz_seconds, profile_dir=profile))
                from felfw.perf.target import sysbench_rate, target_estimate

                out["target_estimate"] = target_estimate(sysbench_rate(), out.get("firmware_100hz"))
                bar(4, 5)
            if "sim" in steps and importlib.util.find_spec("sim.bench") is not None:
                from sim import bench as sim_bench

                out["sim"] = sim_bench.report()
                firmware = firmware_plugins()
                out["sim"]["single_run_standard_firmware"] = {
                    "scenario": "work-cycle", "plugins": sorted(firmware), "effects": "all",
                    "realtime_factor": round(sim_bench.realtime_factor(controllers=firmware), 1)}
            if "cli" in steps:
                out["cli_help"] = bench_help()
            bar(5, 5)
        if json_out:
            emit_json(out)
            return
        con = console()
        rows = []
        for key in ("core_100hz", "core_1khz"):
            if key in out:
                c = out[key]
                rows.append([f"{c['plugins']} plugins @ {c['rate_hz']:g} Hz", c["tick_us"]["p50"], c["tick_us"]["p99"],
                             c["tick_us"]["max"], c["lateness_us"]["p50"], c["lateness_us"]["p99"], c["overruns"]])
        if rows:
            con.print(table("core tick (µs)", ["what", "p50", "p99", "max", "late p50", "late p99", "overruns"], rows))
        if "firmware_floor" in out:
            st, cold, fl = out["firmware_stepped"], out["firmware_stepped_cold"], out["firmware_floor"]
            con.print(f"stepped firmware tick p50: {st['tick_us']['p50']} µs back to back, {cold['tick_us']['p50']} µs "
                      f"after a {fl['sleep_before_tick_s'] * 1e3:g} ms sleep; with every plugin a no-op (the floor): "
                      f"{fl['tick_us']['p50']} / {fl['tick_us_cold']['p50']} µs")
        for key in ("firmware_100hz", "firmware_1khz"):
            if key in out:
                print_firmware(con, key, out[key])
        est = out.get("target_estimate", {})
        for board in ("pi4", "pi5"):
            if "tick_us" in est.get(board, {}):
                e = est[board]
                con.print(f"{board}: {e['slowdown']}x slower per core (sysbench): tick p50 ~{e['tick_us']['p50']:.0f} µs, "
                          f"p99 ~{e['tick_us']['p99']:.0f} µs of 10 ms")
        if "fast_paths" in out:
            con.print(table("fast paths against what they replaced (µs per call, interleaved)",
                            ["what", "reference", "fast", "ratio"],
                            [[k, v["reference_us"], v["fast_us"], v["ratio"]] for k, v in out["fast_paths"].items()]))
        if "put" in out:
            con.print(f"one signal put: {out['put']['put_with_encode_us']} µs (encode {out['put']['encode_only_us']} µs)")
        if "publish_tick" in out:
            p = out["publish_tick"]
            con.print(f"publishing {p['signals']} signals to a subscriber, loop thread's share p50: "
                      f"{p['loop_thread']['publish_us']['p50']} µs putting there, {p['put_thread']['publish_us']['p50']} µs "
                      f"with the put thread (process CPU per tick {p['loop_thread']['process_cpu_us_per_tick']} / "
                      f"{p['put_thread']['process_cpu_us_per_tick']} µs)")
        if "sim" in out:
            con.print(f"simulator: {out['sim']}")
        if "cli_help" in out:
            h = out["cli_help"]
            con.print(f"felfw --help: {h['wall_s']['median']} s wall (median of {h['runs']}), "
                      f"{h['cpu_s_median']} s CPU")


def print_firmware(con, key: str, f: dict) -> None:
    t = f["tick_us"]
    con.print(table(f"{key}: the cab firmware against a replayed work cycle, {f['seconds']:g} s wall clock, bus on",
                    ["what", "value"],
                    [["tick p50 / p99 / max", f"{t['p50']:.0f} / {t['p99']:.0f} / {t['max']:.0f} µs"],
                     ["core's own share (mean)", f"{f['core']['mean_us']:.0f} µs, {100 * (f['core']['share_of_tick'] or 0):.0f} %"],
                     ["overruns (skipped ticks)", f"{f['overruns']} ({f['skipped_ticks']})"],
                     ["CPU share (process / loop thread)", f"{f['cpu_share']['process']} / {f['cpu_share']['loop_thread']}"],
                     ["RSS steady / peak", f"{f['rss_mb']['steady']} / {f['rss_mb']['peak']} MB"],
                     ["start to first tick", f"{f['start_to_first_tick_s']} s"]]))
    con.print(table("plugins (µs)", ["plugin", "type", "p50", "p99", "mean"],
                    [[n, p["type"], p["p50_us"], p["p99_us"], p["mean_us"]] for n, p in f["plugins"].items()]))


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 0
