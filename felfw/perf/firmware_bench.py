"""The firmware benchmark (`felfw bench`, keys firmware_100hz and firmware_1khz).

The standard cab firmware (deploy/machines/cab-example.yaml: CAN sensor and valve drivers, the
IMU reader, gamma, ESL, flow limit, watchdog, sd_notify) plus the payload estimator and the MCAP
logger, in its own process started as `felfw run` starts it, on the wall clock with the bus on.
Its inputs come from another process (felfw.perf.replay) replaying a recorded work cycle at its
own rate: sensor frames on the Zenoh-carried CAN channel, Xsens messages on a pseudo-terminal.
No plant is in the loop, so every microsecond measured is the firmware's.

Measured from outside, as systemd and the OS see the process: start-up from the sd_notify
datagrams (READY=1 at activate, the first WATCHDOG=1 from tick 0's write phase), the CPU time and
resident memory from /proc/<pid> and wait4(). From inside (the run's report): tick and plugin
execution times, overruns.
"""

from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from felfw.bus.session import free_port
from felfw.clock import SteppedClock
from felfw.errors import UserError

MACHINE = "cab"
CHANNEL = "can0"
WATCHDOG_USEC = 1_000_000  # WatchdogSec=1s, as deploy/systemd/felfw-firmware.service
SAMPLE_PERIOD_S = 0.25  # /proc sampling of the firmware process
# firmware_stepped_cold's sleep before each tick: a 100 Hz period less about what a tick takes
COLD_GAP_S = 0.0095
FLOOR_SECONDS = 15.0  # firmware_floor's runs: 1500 ticks at 100 Hz, enough for a p99
STEADY_SKIP_S = 2.0  # the CPU share is taken from this long after the first tick
PROFILE_RATE_HZ = 997  # py-spy samples per second (not a multiple of the tick rate)


@dataclass
class FirmwareInputs:
    """What the benchmark feeds the firmware: the recording and the payload calibration."""

    workdir: Path
    recording: Path
    calibration: Path


def prepare_inputs(workdir: Path, loader: str = "RL-80", implement: str = "bucket-200", seed: int = 0,
                   calibration: Path | None = None, duration_s: float | None = None) -> FirmwareInputs:
    """Record the work cycle (its whole duration, or duration_s) and, unless a calibration is
    given, calibrate the payload estimator on the simulated machine as `felfw demo` does (~10 s)."""
    from felfw.perf.work_cycle import record_work_cycle

    workdir.mkdir(parents=True, exist_ok=True)
    recording = record_work_cycle(loader, implement, seed=seed, duration_s=duration_s).save(workdir / "work-cycle.npz")
    if calibration is None:
        from felfw.cli.demo import calibrate_payload

        calibration = calibrate_payload(workdir, seed)
    return FirmwareInputs(workdir, recording, calibration)


def firmware_layer(pty: str, can_endpoint: str, bus_endpoint: str, rate_hz: float, inputs: FirmwareInputs,
                   tag: str) -> dict[str, Any]:
    """The cab layer with the bench's endpoints: CAN over Zenoh to the feeder, the IMU on its
    pty, the bus a peer on loopback. The loop thread keeps the cab's SCHED_FIFO priority (the
    deployed policy: without it a shared machine's other tasks preempt the tick, and its p99 is
    theirs), but not the cab's CPU pinning, whose cores this machine may not have."""
    can_params = {"interface": "zenoh", "channel": CHANNEL,
                  "bus_options": {"machine": MACHINE, "connect": [can_endpoint]}}
    return {
        "extends": ["cab-example"],
        "machine": {"name": MACHINE},
        "scheduler": {"rate_hz": rate_hz, "realtime": {"cpus": None}},
        "bus": {"mode": "peer", "listen": [bus_endpoint], "connect": [], "scouting_multicast": False,
                "config_file": None},
        "plugins": {
            "sensors": {"params": can_params},
            "valves": {"params": can_params},
            "imu": {"params": {"port": pty}},
            "payload": {"type": "payload.rls", "params": {"calibration_file": str(inputs.calibration)}},
            "log": {"type": "log.mcap", "params": {"path": str(inputs.workdir / f"firmware-{tag}.mcap")}},
        },
    }


class NotifyListener:
    """The systemd side of sd_notify: timestamps (time.time()) the first READY=1 and WATCHDOG=1."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        path.unlink(missing_ok=True)  # a socket file left by an earlier run in this folder
        self.sock.bind(str(path))
        self.sock.settimeout(0.2)
        self.first: dict[str, float] = {}
        self.pings = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-notify", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(4096)
            except socket.timeout:
                continue
            except OSError:
                return
            now = time.time()
            for line in data.decode(errors="replace").splitlines():
                key = line.split("=", 1)[0]
                self.first.setdefault(key, now)
                self.pings += key == "WATCHDOG"

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.sock.close()
        self.path.unlink(missing_ok=True)


class ProcSampler:
    """CPU time (process and its main thread), resident memory and its high-water mark of a pid,
    every period. The high-water mark (VmHWM) belongs to the exec'd image; wait4's ru_maxrss
    also counts the pages the child shared with this (large) process between fork and exec."""

    def __init__(self, pid: int, period_s: float = SAMPLE_PERIOD_S) -> None:
        self.pid = pid
        self.period = period_s
        self.tck = os.sysconf("SC_CLK_TCK")
        self.samples: list[tuple[float, float, float, float]] = []  # (time, cpu s, main thread cpu s, rss MB)
        self.hwm_mb: float | None = None
        self._thread_cpu_s: dict[str, float] = {}  # tid -> its CPU seconds at the last reading
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-proc", daemon=True)
        self._thread.start()

    def _cpu(self, path: str) -> float:
        with open(path) as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / self.tck  # utime, stime (proc(5), after the comm)

    def _cpu_s(self) -> tuple[float, float]:
        """(process, main thread) CPU seconds. schedstat counts nanoseconds on the CPU; stat's
        clock ticks (10 ms) can't resolve a 3 % loop over a one-second window (it read 0)."""
        task = f"/proc/{self.pid}/task"
        try:
            main = 0.0
            for tid in os.listdir(task):
                try:
                    with open(f"{task}/{tid}/schedstat") as f:
                        ns = int(f.read().split()[0]) / 1e9
                except FileNotFoundError:
                    continue  # the thread ended between the listing and the read: its last reading stands
                self._thread_cpu_s[tid] = ns
                if tid == str(self.pid):
                    main = ns
            # a thread that has ended keeps the time it ran: the sum over the live ones alone would
            # fall when one ends (the run's last sample, at shutdown, fell below the loop thread's)
            return sum(self._thread_cpu_s.values()), main
        except (OSError, ValueError, IndexError):
            return self._cpu(f"/proc/{self.pid}/stat"), self._cpu(f"{task}/{self.pid}/stat")

    def _rss_mb(self) -> float | None:
        rss = None
        with open(f"/proc/{self.pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    self.hwm_mb = int(line.split()[1]) / 1024.0
                elif line.startswith("VmRSS:"):
                    rss = int(line.split()[1]) / 1024.0
        return rss  # None: a process that has exited (a zombie) has no memory left to report

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            try:
                rss = self._rss_mb()
                if rss is None:
                    return
                self.samples.append((time.time(), *self._cpu_s(), rss))
            except (OSError, ValueError, IndexError):
                return  # the process has exited

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def share(self, t_from: float, t_to: float) -> dict[str, float | None]:
        inside = [s for s in self.samples if t_from <= s[0] <= t_to]
        if len(inside) < 2 or inside[-1][0] - inside[0][0] <= 0:
            return {"process": None, "loop_thread": None}
        (ta, ca, ma, _), (tb, cb, mb, _) = inside[0], inside[-1]
        return {"process": round((cb - ca) / (tb - ta), 4), "loop_thread": round((mb - ma) / (tb - ta), 4)}


def _read_ready_line(proc: subprocess.Popen, timeout_s: float) -> str:
    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    line = proc.stdout.readline().strip() if ready else ""
    if not line.startswith("ready "):
        raise UserError(f"bench: the work-cycle feeder did not start ({line or 'no output'}); "
                        f"see {proc.args[-1]}")
    return line.split(" ", 1)[1]


def _stop_process(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    if proc.poll() is None:
        try:
            if proc.stdin:
                proc.stdin.close()
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def start_profiler(pid: int, out: Path, rate_hz: int = PROFILE_RATE_HZ) -> subprocess.Popen:
    """py-spy attached to the firmware, collapsed stacks (one line per stack and its sample count)
    of the threads that hold the GIL; a UserError when py-spy is missing."""
    import shutil

    exe = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    if not Path(exe).is_file():
        raise UserError("bench --profile: py-spy is not installed (pip install -e '.[test]')")
    return subprocess.Popen([exe, "record", "--pid", str(pid), "--rate", str(rate_hz), "--format", "raw", "--gil",
                             "--output", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def run_firmware(inputs: FirmwareInputs, rate_hz: float, seconds: float, tag: str,
                 profile_dir: Path | None = None) -> dict[str, Any]:
    """One run of the cab firmware against the replayed work cycle; the figures of one bench key.
    With profile_dir, py-spy samples the firmware throughout (its cost shows in the figures)."""
    import yaml

    work = inputs.workdir
    can_ep, bus_ep = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    feed_report, run_out = work / f"feed-{tag}.json", work / f"run-{tag}.json"
    feed_log, run_log = open(work / f"feed-{tag}.log", "w"), open(work / f"run-{tag}.log", "w")
    notify = NotifyListener(work / f"notify-{tag}.sock")
    feeder = child = profiler = None
    load_before = os.getloadavg()[0]
    try:
        feeder = subprocess.Popen([sys.executable, "-m", "felfw.perf.replay", str(inputs.recording), "--listen", can_ep,
                                   "--machine", MACHINE, "--channel", CHANNEL, "--watch", bus_ep,
                                   "--report", str(feed_report)],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=feed_log, text=True)
        pty = _read_ready_line(feeder, 60.0)
        layer = work / f"firmware-{tag}.yaml"
        layer.write_text(yaml.safe_dump(firmware_layer(pty, can_ep, bus_ep, rate_hz, inputs, tag)))
        env = dict(os.environ, NOTIFY_SOCKET=str(notify.path), WATCHDOG_USEC=str(WATCHDOG_USEC))
        env.pop("WATCHDOG_PID", None)
        t_spawn = time.time()
        child = subprocess.Popen([sys.executable, "-m", "felfw.perf.firmware_run", "--config", str(layer),
                                  "--rate", f"{rate_hz:g}", "--duration", f"{seconds:g}", "--out", str(run_out)],
                                 stdout=run_log, stderr=run_log, env=env)
        sampler = ProcSampler(child.pid)
        if profile_dir is not None:
            # the steady loop only: from a second after the first tick (tick 0 drains the frames
            # queued while the firmware started, which would dominate the samples)
            deadline = time.time() + 120.0
            while "WATCHDOG" not in notify.first and child.poll() is None and time.time() < deadline:
                time.sleep(0.05)
            time.sleep(1.0)
            profiler = start_profiler(child.pid, Path(profile_dir) / f"firmware-{tag}.txt")
        _, status, rusage = os.wait4(child.pid, 0)
        t_exit = time.time()
        child.returncode = os.waitstatus_to_exitcode(status)
        sampler.close()
        _stop_process(feeder)
    finally:
        for proc in (child, feeder):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
        if profiler is not None:
            try:
                profiler.wait(30.0)  # py-spy writes its file once the process it samples has exited
            except subprocess.TimeoutExpired:
                profiler.kill()
                profiler.wait()
        notify.close()
        feed_log.close()
        run_log.close()
    if child.returncode != 0 or not run_out.is_file():
        tail = (work / f"run-{tag}.log").read_text().strip().splitlines()[-3:]
        raise UserError(f"bench: the firmware exited with {child.returncode}: {' | '.join(tail) or 'no output'}")
    run = json.loads(run_out.read_text())
    feed = json.loads(feed_report.read_text()) if feed_report.is_file() else {"error": "no feeder report"}
    return summarise(run, feed, notify, sampler, rusage, t_spawn, t_exit, rate_hz, seconds, load_before)


def summarise(run: dict, feed: dict, notify: NotifyListener, sampler: ProcSampler, rusage, t_spawn: float,
              t_exit: float, rate_hz: float, seconds: float, load_before: float) -> dict[str, Any]:
    rep, tot = run["report"], run["totals"]
    ticks = max(1, tot["ticks"])
    tick_mean_ns = tot["tick_ns"] / ticks
    plugins_ns = sum(tot["plugins_ns"].values())
    core_mean_ns = (tot["tick_ns"] - plugins_ns) / ticks
    plugins = {}
    for name, p in rep["plugins"].items():
        calls = tot["plugin_calls"].get(name, 0)
        plugins[name] = {"type": p["type"], "rate_hz": p["rate_hz"], "p50_us": p["p50_us"], "p99_us": p["p99_us"],
                         "max_us": p["max_us"],
                         "mean_us": round(tot["plugins_ns"][name] / calls / 1000.0, 2) if calls else 0.0}
    first_tick = notify.first.get("WATCHDOG")
    ready = notify.first.get("READY")
    # a short run (the tests' 3 s) keeps two thirds of itself for the CPU window
    steady_from = (first_tick or t_spawn) + min(STEADY_SKIP_S, seconds / 3.0)
    rss = [s[3] for s in sampler.samples]
    faults = rep.get("faults", [])
    return {
        "rate_hz": rate_hz, "seconds": seconds, "clock": rep["clock"], "bus": True,
        "plugins_run": list(rep["plugins"]),
        "ticks": rep["ticks"], "overruns": rep["overruns"], "skipped_ticks": rep["skipped_ticks"],
        "realtime": rep.get("realtime"),
        "tick_us": rep["tick_us"] | {"mean": round(tick_mean_ns / 1000.0, 2)},
        "lateness_us": rep["lateness_us"],
        "between_ticks_us": rep.get("between_ticks_us"),
        "gc_after_tick_us": rep.get("gc_after_tick_us"),
        "plugins": plugins,
        "core": {"mean_us": round(core_mean_ns / 1000.0, 2),
                 "share_of_tick": round(core_mean_ns / tick_mean_ns, 3) if tick_mean_ns else None},
        "cpu_share": sampler.share(steady_from, t_exit - 0.5),
        "cpu_share_lifetime": round((rusage.ru_utime + rusage.ru_stime) / max(1e-9, t_exit - t_spawn), 4),
        "rss_mb": {"steady": round(rss[-1], 1) if rss else None,
                   "peak": round(sampler.hwm_mb, 1) if sampler.hwm_mb is not None else None,
                   "peak_wait4": round(rusage.ru_maxrss / 1024.0, 1)},
        "start_to_ready_s": round(ready - t_spawn, 3) if ready else None,
        "start_to_first_tick_s": round(first_tick - t_spawn, 3) if first_tick else None,
        "startup_s": {"interpreter": round(run["t_main"] - t_spawn, 3),
                      "imports": round(run["t_imported"] - run["t_main"], 3),
                      "config_and_start": round(run["t_started"] - run["t_imported"], 3)},
        "heavy_modules_at_start": run["heavy_modules_at_start"],
        "heavy_modules_loaded": run["heavy_modules_loaded"],
        "watchdog_pings": notify.pings,
        "faults": {"raised": len(faults), "codes": sorted({f["code"] for f in faults}),
                   "first": [{k: f[k] for k in ("tick", "plugin", "code", "message")} for f in faults[:10]]},
        "drivers": {name: rep.get(name) for name in ("sensors", "imu", "valves", "log", "sd_notify")},
        "bus_puts": tot.get("bus"),
        "feed": feed,
        "load_avg_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }


def bench_firmware(seconds_100hz: float = 30.0, seconds_1khz: float = 10.0, workdir: Path | None = None,
                   progress=None, profile_dir: Path | None = None) -> dict[str, dict[str, Any]]:
    """firmware_stepped (and _cold), firmware_floor, firmware_100hz and firmware_1khz (a zero
    duration leaves that run out)."""
    with tempfile.TemporaryDirectory(prefix="felfw-bench-") as tmp:
        work = Path(workdir) if workdir else Path(tmp)
        inputs = prepare_inputs(work)
        out = {"firmware_stepped": bench_firmware_stepped(inputs)}
        out["firmware_stepped_cold"] = bench_firmware_stepped(inputs, repeats=1, gap_s=COLD_GAP_S)
        out["firmware_floor"] = bench_firmware_floor(inputs)
        for key, rate, secs in (("firmware_100hz", 100.0, seconds_100hz), ("firmware_1khz", 1000.0, seconds_1khz)):
            if secs > 0:
                out[key] = run_firmware(inputs, rate, secs, key.split("_")[1], profile_dir)
                if progress:
                    progress(key)
        return out


class SleepBeforeTickClock(SteppedClock):
    """The stepped clock with a sleep before every tick: the same ticks and results as a stepped
    run, but each tick starts after the loop thread slept as the 100 Hz wall-clock loop does, so
    it runs on caches the rest of the machine has used in between."""

    def __init__(self, period_s: float, gap_s: float) -> None:
        super().__init__(period_s)
        self.gap = gap_s

    def wait_tick(self, k: int, idle=None) -> tuple[int, float]:
        time.sleep(self.gap)
        return super().wait_tick(k, idle)


def no_op_plugins(sched) -> None:
    """runtime.run's on_started: every plugin's update() does nothing and succeeds, so a tick is
    the core's own work alone (the slots, the ports' sampling, the calls, the statistics)."""
    for slot in sched.order:
        slot.plugin.update = _succeed


def _succeed(t: float, dt: float) -> bool:
    return True


def bench_firmware_floor(inputs: FirmwareInputs, seconds: float = FLOOR_SECONDS) -> dict[str, Any]:
    """`firmware_floor`: the stepped firmware of bench_firmware_stepped with every plugin a no-op,
    back to back and with the cold sleep before each tick. Its cold p50 is what this machine
    charges for a tick of this core and plugin set before any plugin does any work, so the
    target less it is what every plugin's work and the bus may spend."""
    warm = bench_firmware_stepped(inputs, repeats=3, seconds=seconds, null_plugins=True)
    cold = bench_firmware_stepped(inputs, repeats=1, gap_s=COLD_GAP_S, seconds=seconds, null_plugins=True)
    return {"seconds": seconds, "clock": "stepped", "bus": False, "plugins": sorted(warm["plugins"]),
            "tick_us": warm["tick_us"], "tick_us_cold": cold["tick_us"], "sleep_before_tick_s": COLD_GAP_S,
            "note": "every plugin's update() a no-op: the core's own tick, warm and cold"}


def bench_firmware_stepped(inputs: FirmwareInputs, repeats: int = 3, gap_s: float = 0.0, seconds: float | None = None,
                           null_plugins: bool = False) -> dict[str, Any]:
    """The standard firmware's plugins (deploy/machines/firmware.yaml, world-frame gamma) and the
    payload estimator in this process on the stepped clock, fed the recording by `perf.recording`
    instead of the drivers, bus off: the plugins' own cost without threads, GIL hand-overs or
    wall-clock stalls. Per plugin the lowest p50 of `repeats` runs (the run least disturbed by
    the rest of this shared machine) and that run's p99. gap_s > 0 sleeps that long before each
    tick (`firmware_stepped_cold`): the plugins' cost when each tick starts cold, as at 100 Hz.
    seconds: the first seconds of the recording (default all); null_plugins: firmware_floor's runs."""
    from felfw.config import load_config
    from felfw.config.loader import layer_path, read_yaml
    from felfw.perf.work_cycle import load_recording, recording_source_type
    from felfw.registry import register_type
    from felfw.runtime import run

    register_type("perf.recording", recording_source_type())
    plugins = read_yaml(layer_path("machines", "firmware"))["plugins"]
    plugins.update({"src": {"type": "perf.recording", "params": {"path": str(inputs.recording)}},
                    "payload": {"type": "payload.rls", "params": {"calibration_file": str(inputs.calibration)}}})
    cfg = load_config("RL-80", "bucket-200", overrides={"machine": {"name": "stepped"}, "bus": {"enabled": False},
                                                        "plugins": plugins})
    whole = load_recording(inputs.recording).ticks / cfg.scheduler.rate_hz
    seconds = whole if seconds is None else min(seconds, whole)
    best: dict[str, dict[str, Any]] = {}
    ticks = None
    for _ in range(repeats):
        clock = SleepBeforeTickClock(1.0 / cfg.scheduler.rate_hz, gap_s) if gap_s > 0 else None
        rep = run(cfg, seconds, realtime=False, bus=False, clock=clock,
                  on_started=no_op_plugins if null_plugins else None).report
        for name, p in rep["plugins"].items():
            if name not in best or p["p50_us"] < best[name]["p50_us"]:
                best[name] = {"type": p["type"], "p50_us": p["p50_us"], "p99_us": p["p99_us"]}
        if ticks is None or rep["tick_us"]["p50"] < ticks["p50"]:
            ticks = rep["tick_us"]
    out = {"seconds": seconds, "repeats": repeats, "clock": "stepped", "bus": False, "tick_us": ticks,
           "plugins": best, "note": "perf.recording stands in for the CAN and IMU drivers"}
    if gap_s > 0:
        out["sleep_before_tick_s"] = gap_s
    return out
