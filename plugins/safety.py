"""safety.watchdog: sensor watchdogs and the per-function safe-state flags (issue 8).

Every watched signal is checked every tick for stale, stuck, out-of-range and noisy values,
and the angles against the cylinder extensions through h1, h2 when x1, x2 are fitted; the
tractor pitch (world-frame ESL) when an IMU writes it, its stuck check against the IMU's rate. A fault
is published with code ``sensor.<kind>.<signal>`` in the tick it is detected. The flags
``safety_esl_ok`` and ``safety_payload_ok`` drop in that same tick (the functions that read
them sort after this plugin), and rise again only after every fault of theirs has cleared;
the ESL then still waits for the driver to re-engage.
"""

from __future__ import annotations

import math

from pydantic import Field

from felfw.model import LoaderModel
from felfw.plugin import Phase, Plugin, PluginParams
from felfw.safety.attitude import StuckAgainstRate
from felfw.safety.watchdog import NO_FAULTS, Debounce, MonitorLimits, SignalMonitors
from felfw.ports import In, Out, param

BAR = 1e5
DEG = math.pi / 180.0
ANGLES = ("theta1", "theta2")
PRESSURES = ("p1a", "p1b", "p2a", "p2b")
EXTENSIONS = ("x1", "x2")
ATTITUDE = ("pitch",)  # the world-frame ESL's input; its stuck check needs the IMU's rate about y
FAULT_KINDS = ("stale", "stuck", "range", "noisy")  # the order faults of one signal are raised in a tick


class _RateStuck:
    """One watched signal's stuck check against a rate of turn (the pitch's against the IMU's
    rate about y): its index among the monitors' signals, the signal, the detector, the rate's
    port and the signal's last sequence number seen (its samples' freshness)."""

    __slots__ = ("index", "signal", "detector", "rate", "last_seq")

    def __init__(self, index: int, signal, detector: StuckAgainstRate, rate) -> None:
        self.index, self.signal, self.detector, self.rate = index, signal, detector, rate
        self.last_seq = -1


class SafetyWatchdog(Plugin):
    class Params(PluginParams):
        timeout_s: float = Field(0.05, gt=0, le=5, description="a sample older than this is stale [s]")
        stuck_s: float = Field(0.5, gt=0, le=60, description="bit-identical samples for this long are stuck [s]")
        clear_s: float = Field(0.5, ge=0, le=60, description="a fault clears after its condition is gone this long [s]")
        angle_margin_deg: float = Field(3.0, ge=0, le=30, description="allowed reading beyond the stroke limits [deg]")
        angle_noise_max_deg: float = Field(0.25, gt=0, le=10, description="largest median |2nd difference| of an angle [deg]")
        pressure_noise_max_bar: float = Field(60.0, gt=0, le=200, description="largest median |2nd difference| of a pressure [bar]")
        # Clean runs of the scenario library with ESL reach a median |2nd difference| of 0.12 deg
        # on the angles and 31 bar on the tilt pressures (the cylinder rings at ~27 Hz after valve
        # moves): the defaults sit above those, far below a failed sensor's scatter.
        extension_noise_max_m: float = Field(0.005, gt=0, le=0.1, description="largest median |2nd difference| of x1, x2 [m]")
        disagreement_max_m: float = Field(0.012, gt=0, le=0.2, description="largest |h(theta) - x| [m]")
        pitch_range_deg: float = Field(30.0, gt=0, le=90, description="largest |pitch| a working tractor reads [deg]")
        pitch_rotation_min_deg: float = Field(1.0, gt=0, le=30, description="IMU rotation about y an unchanged pitch "
                                              "must not miss (1 s memory) [deg]")
        esl_sensors: list[str] = Field(["theta1", "theta2", "x1", "x2", "pitch"], description="faults that switch ESL off")
        payload_sensors: list[str] = Field(["theta1", "theta2", "p1a", "p1b", "p2a", "p2b", "pitch"],
                                           description="faults that invalidate the payload estimate")

    phase = Phase.UPDATE
    # raw: the monitors judge stamps, sequence numbers and stale values themselves
    theta1 = In("rad", raw=True)
    theta2 = In("rad", raw=True)
    p1a = In("Pa", raw=True)
    p1b = In("Pa", raw=True)
    p2a = In("Pa", raw=True)
    p2b = In("Pa", raw=True)
    x1 = In("m", raw=True, required=False)
    x2 = In("m", raw=True, required=False)
    pitch = In("rad", raw=True, required=False)
    imu_wy = In("rad/s", timeout_s=param("timeout_s"), required=False)  # the pitch's stuck check
    safety_esl_ok = Out("bool", description="1 while the ESL's sensors are healthy")
    safety_payload_ok = Out("bool", description="1 while the payload estimator's sensors are healthy")

    def configure(self):
        p, cfg, io = self.params, self.ctx.machine, self.io
        self.model = LoaderModel.from_config(cfg)
        lo1, hi1 = (math.radians(a) for a in cfg.loader.boom_angle_range_deg)
        lo2, hi2 = (math.radians(a) for a in cfg.loader.tool_angle_range_deg)
        m = p.angle_margin_deg * DEG
        plo, phi = (b * BAR for b in cfg.sensors.cylinder_pressures.range_bar)
        xs = [n for n in EXTENSIONS if io[n].connected]
        limits = {
            "theta1": MonitorLimits(p.timeout_s, p.stuck_s, lo1 - m, hi1 + m, p.angle_noise_max_deg * DEG),
            "theta2": MonitorLimits(p.timeout_s, p.stuck_s, lo2 - m, hi2 + m, p.angle_noise_max_deg * DEG),
            **{n: MonitorLimits(p.timeout_s, p.stuck_s, plo, phi, p.pressure_noise_max_bar * BAR) for n in PRESSURES},
        }
        stroke = {"x1": self.model.lift, "x2": self.model.tilt}
        for n in xs:
            cyl = stroke[n]
            ends = [float(cyl.position(a)) for a in ((lo1, hi1) if n == "x1" else (lo2, hi2))]
            # x1, x2 have no noise above their resolution: a still boom reads bit-identical values,
            # so a stuck extension sensor is found by the disagreement with its angle instead
            limits[n] = MonitorLimits(p.timeout_s, math.inf, min(ends) - 0.02, max(ends) + 0.02, p.extension_noise_max_m)
        # pitch: a noise-free reading on flat ground is bit-identical, so stuck is judged against the gyro
        for n in ATTITUDE:
            if io[n].connected:
                r = p.pitch_range_deg * DEG
                limits[n] = MonitorLimits(p.timeout_s, math.inf, -r, r, p.angle_noise_max_deg * DEG)
        names = list(limits)
        # per watched signal, in one monitor for all (one call a tick): its fault codes, and the
        # signal's check against the gyro for those with one (the pitch)
        self.monitors = SignalMonitors([io[n].signal for n in names], limits.values())
        self.watch = [(n, io[n].signal, [(k, f"sensor.{k}.{n}") for k in FAULT_KINDS]) for n in names]
        self.rate_stuck = [_RateStuck(i, io[n].signal, StuckAgainstRate(p.pitch_rotation_min_deg * DEG), self.imu_wy)
                           for i, n in enumerate(names) if n in ATTITUDE]
        self.pairs = [(a, x, io[a].signal, io[x].signal, stroke[x], f"sensor.disagree.{a}")
                      for a, x in (("theta1", "x1"), ("theta2", "x2")) if x in xs]
        self.debounce: dict[str, Debounce] = {}
        self.judged: set[str] = set()  # signals with a debounce: their absent faults must be judged too
        self.esl_set, self.payload_set = set(p.esl_sensors), set(p.payload_sensors)
        self.active_codes: dict[str, str] = {}  # code -> signal
        self.counts: dict[str, int] = {}

    def activate(self):
        self.monitors.reset()
        for check in self.rate_stuck:
            check.detector.reset()
        self.debounce.clear()
        self.judged.clear()
        self.active_codes.clear()

    def _judge(self, t: float, code: str, signal: str, present: bool, message: str) -> None:
        deb = self.debounce.get(code)
        if deb is None:
            if not present:
                return
            deb = self.debounce[code] = Debounce(self.params.clear_s)
            self.judged.add(signal)
        raised, cleared = deb.update(t, present)
        if raised:
            self.active_codes[code] = signal
            self.counts[code] = self.counts.get(code, 0) + 1
            self.ctx.fault(code, message)
        elif cleared:
            self.active_codes.pop(code, None)
            self.ctx.clear_fault(code)

    def update(self, t, dt):
        faulty = self.monitors.check(t)  # {index: kinds}: empty (and shared) while all are healthy
        for check in self.rate_stuck:
            s, rate = check.signal, check.rate
            seq = s.seq
            fresh = seq != check.last_seq and s.valid
            check.last_seq = seq
            if check.detector.check(s.value, fresh, rate.value if rate.fresh else None, dt):
                i = check.index
                kinds = faulty.get(i, NO_FAULTS)
                if "stale" not in kinds:
                    faulty = {**faulty, i: [*kinds, "stuck"]}
        if faulty or self.judged:
            for i, (name, s, codes) in enumerate(self.watch):
                kinds = faulty.get(i, NO_FAULTS)
                if not kinds and name not in self.judged:
                    continue  # healthy, and no fault of it to clear
                for kind, code in codes:
                    present = kind in kinds
                    if present or code in self.debounce:
                        self._judge(t, code, name, present, f"{name} {kind}: value {s.value:.6g} {s.unit} at t={s.stamp:.3f} s")
        for a, x, sa, sx, cyl, code in self.pairs:
            ok = sa.valid and sx.valid
            err = abs(cyl.position(sa.value) - sx.value) if ok else 0.0  # |h(theta) - x|, m
            present = ok and err > self.params.disagreement_max_m
            if present or code in self.debounce:
                self._judge(t, code, a, present, f"{a} and {x} disagree by {err * 1000:.1f} mm through h{a[-1]}")
        esl_ok = payload_ok = 1.0
        if self.active_codes:  # the usual tick has none: no sets to build
            bad = set(self.active_codes.values())
            esl_ok, payload_ok = 0.0 if bad & self.esl_set else 1.0, 0.0 if bad & self.payload_set else 1.0
        self.safety_esl_ok.set(esl_ok, t)
        self.safety_payload_ok.set(payload_ok, t)

    def report(self):
        return {"faults_raised": dict(sorted(self.counts.items())), "active": sorted(self.active_codes)}
