"""can.sensors and can.valves in the real scheduler, on python-can's virtual bus; the machine side
(sensors and valve ECU) is played by the test through the same DBC codec."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import uuid

import can
import pytest

from felfw.config import load_config
from felfw.drivers.can_codec import CanDatabase, CanReceiver, CanTransmitter, frame_checksum
from felfw.scheduler import Scheduler

DEG = math.pi / 180
SENSORS = ["theta1", "theta2", "p1a", "p1b", "p2a", "p2b", "ps", "ppb", "joy_boom", "joy_tool", "esl_enable", "x1"]


class Machine:
    """The loader's side of the bus: sensor frames out at their DBC rates, valve frames in."""

    def __init__(self, channel: str, interface: str = "virtual") -> None:
        self.db = CanDatabase()
        self.bus = can.Bus(interface=interface, channel=channel, **ZENOH_OPTIONS.get(interface, {}))
        self.tx = CanTransmitter(self.db)
        self.valves = CanReceiver(self.db, node="Valves")
        self.commands: list[tuple[float, float]] = []
        self.theta1_deg, self.joy_boom, self.x1 = 80.0, 0.0, 0.3
        self.silent: set[str] = set()

    def send(self, name: str, values: dict, raw: bytes | None = None) -> None:
        fid, data = self.tx.encode(name, values)
        self.bus.send(can.Message(arbitration_id=fid, data=raw if raw is not None else data, is_extended_id=False))

    def tick(self, k: int) -> None:
        frames = {"BoomToolAngles": {"theta1": self.theta1_deg * DEG, "theta2": 10 * DEG},
                  "LiftPressures": {"p1a": 80e5, "p1b": 5e5}, "TiltPressures": {"p2a": 20e5, "p2b": 30e5},
                  "SupplyPressures": {"ps": 95e5, "ppb": 2e5}, "CylinderExtensions": {"x1": self.x1, "x2": 0.2}}
        for name, values in frames.items():
            if name not in self.silent:
                self.send(name, values)
        if k % 2 == 0 and "JoystickState" not in self.silent:
            self.send("JoystickState", {"joy_boom": self.joy_boom, "joy_tool": 0.0, "esl_enable": 1})

    def drain_commands(self) -> None:
        while (msg := self.bus.recv(0.0)) is not None:
            if msg.arbitration_id == self.db.frame("ValveCommand").frame_id:
                assert self.valves.decode(msg.arbitration_id, msg.data, 0.0) == []
                self.commands.append((self.valves.signals["u1"].value, self.valves.signals["u2"].value))

    def close(self) -> None:
        self.bus.shutdown()


ZENOH_OPTIONS = {"zenoh": {"machine": "rig"}}  # python-can kwargs of the interface, beside the channel


def make_config(channel: str, interface: str = "virtual", **valve_params):
    bus = {"interface": interface, "channel": channel}
    if interface in ZENOH_OPTIONS:
        bus["bus_options"] = ZENOH_OPTIONS[interface]
    return load_config("RL-80", "bucket-200", overrides={
        "bus": {"enabled": False},
        "calibration": {"theta1_offset_deg": 2.0, "x1_gain": 1.1, "x1_offset_m": -0.01},
        "plugins": {
            "sensors": {"type": "can.sensors", "params": {**bus, "signals": SENSORS}},
            "manual": {"type": "core.manual"},
            "valves": {"type": "can.valves", "params": {**bus, **valve_params}},
        }})


@pytest.fixture(params=["virtual", "zenoh"])
def rig(request):
    """The machine and the firmware on one bus: python-can's virtual one, and the Zenoh one (whose
    sensors read the frames' payloads without a can.Message, ZenohCanBus.recv_raw)."""
    channel = f"t-{uuid.uuid4().hex[:8]}"
    machine = Machine(channel, request.param)
    sched = Scheduler(make_config(channel, request.param))
    sched.start()
    sensors = sched.slots["sensors"].plugin
    assert (sensors._poll == getattr(sensors.bus, "recv_raw", None)) == (request.param == "zenoh")
    yield machine, sched
    sched.stop()
    machine.close()


def run(machine, sched, ticks, first):
    for k in range(first, first + ticks):
        machine.tick(k)
        sched.step(k)
        machine.drain_commands()
    return first + ticks


def active_codes(sched):
    return {f.code for f in sched.faults.active()}


def test_sensor_values_arrive_in_si_with_the_calibration_applied(rig):
    machine, sched = rig
    run(machine, sched, 5, 0)
    s = sched.signals
    assert abs(s["theta1"].value - 82.0 * DEG) < 0.006 * DEG  # raw 80 deg + 2 deg offset
    assert abs(s["x1"].value - (1.1 * 0.3 - 0.01)) < 1e-4  # gain and offset, m
    assert s["p1a"].value == pytest.approx(80e5, abs=1e3) and s["theta1"].valid
    assert s["esl_enable"].value == 1.0
    assert sched.faults.active() == []


def test_valve_commands_are_slew_limited_and_neutral_when_the_joystick_stops(rig):
    machine, sched = rig
    k = run(machine, sched, 5, 0)
    machine.joy_boom = 0.8
    k = run(machine, sched, 10, k)
    u1 = [c[0] for c in machine.commands]
    steps = [b - a for a, b in zip(u1, u1[1:])]
    assert max(steps) <= 0.2 + 2e-4  # 20 /s at 100 Hz
    assert u1[-1] == pytest.approx(0.8, abs=2e-4)
    assert sum(1 for s in steps if s > 0.19) == 4  # 0 -> 0.8 takes four limited ticks
    # the joystick falls silent: its timeout (60 ms) is an error fault: neutral at once, no ramp
    machine.silent.add("JoystickState")
    n0 = len(machine.commands)
    k = run(machine, sched, 8, k)
    assert "can.timeout" in active_codes(sched)
    after = [c[0] for c in machine.commands[n0:]]
    assert after[-1] == 0.0 and not sched.signals["joy_boom"].valid
    first_zero = after.index(0.0)
    assert all(u > 0.7 for u in after[:first_zero])  # straight from 0.8 to 0, no slew on the way down
    # it comes back: the fault clears, commands ramp up again
    machine.silent.clear()
    k = run(machine, sched, 10, k)
    assert "can.timeout" not in active_codes(sched)
    assert machine.commands[-1][0] == pytest.approx(0.8, abs=2e-4)


@pytest.mark.parametrize("kind", ["length", "checksum", "counter", "unknown_id", "range"])
def test_every_kind_of_bad_frame_gives_its_fault_and_no_fresh_value(rig, kind):
    machine, sched = rig
    k = run(machine, sched, 3, 0)
    db = machine.db
    spec = db.frame("BoomToolAngles")
    stamp_before = sched.signals["theta1"].stamp
    machine.silent.add("BoomToolAngles")  # from here only the bad frame carries the angles
    if kind == "length":
        fid, data = machine.tx.encode("BoomToolAngles", {"theta1": 99 * DEG, "theta2": 0.0})
        machine.bus.send(can.Message(arbitration_id=fid, data=data[:7], is_extended_id=False))
    elif kind == "checksum":
        fid, data = machine.tx.encode("BoomToolAngles", {"theta1": 99 * DEG, "theta2": 0.0})
        bad = bytearray(data)
        bad[0] ^= 0x10
        machine.bus.send(can.Message(arbitration_id=fid, data=bytes(bad), is_extended_id=False))
    elif kind == "counter":
        # the sensor's software hangs: the same frame (same counter) again
        last = machine.tx._counter[spec.frame_id]
        machine.tx._counter[spec.frame_id] = (last - 1) % 16
        machine.send("BoomToolAngles", {"theta1": 99 * DEG, "theta2": 0.0})
    elif kind == "unknown_id":
        machine.bus.send(can.Message(arbitration_id=0x555, data=bytes(8), is_extended_id=False))
    elif kind == "range":
        fid, data = machine.tx.encode("BoomToolAngles", {"theta1": 99 * DEG, "theta2": 0.0})
        bad = bytearray(data)
        bad[0:2] = int(round(-20 / 0.01)).to_bytes(2, "little", signed=True)  # -20 deg: below 0
        bad[spec.checksum_byte] = frame_checksum(fid, bad, spec.checksum_byte)
        machine.bus.send(can.Message(arbitration_id=fid, data=bytes(bad), is_extended_id=False))
    sched.step(k)
    codes = active_codes(sched)
    assert f"can.{kind}" in codes
    theta1 = sched.signals["theta1"]
    if kind == "range":
        assert not theta1.valid  # a broken sensor's value is withdrawn at once
    elif kind != "unknown_id":
        assert theta1.stamp == stamp_before and abs(theta1.value - 82 * DEG) < 0.01 * DEG  # 99 deg never got in
    report = sched.slots["sensors"].plugin.report()
    assert report["faults"][f"can.{kind}"] == 1


def test_neutral_on_deactivate_and_close():
    channel = f"t-{uuid.uuid4().hex[:8]}"
    machine = Machine(channel)
    sched = Scheduler(make_config(channel))
    sched.start()
    try:
        machine.joy_boom = 0.6
        run(machine, sched, 10, 0)
        assert machine.commands[-1][0] == pytest.approx(0.6, abs=2e-4)
    finally:
        sched.stop()
    machine.drain_commands()
    assert machine.commands[-1] == (0.0, 0.0)
    machine.close()


EXIT_SCRIPT = textwrap.dedent("""
    import sys
    from felfw.config import load_config
    from felfw.scheduler import Scheduler
    port = sys.argv[1]
    bus = {"interface": "zenoh", "channel": "can0",
           "bus_options": {"machine": "exit", "connect": [f"tcp/127.0.0.1:{port}"]}}
    cfg = load_config("RL-80", "bucket-200", overrides={"bus": {"enabled": False}, "plugins": {
        "u1": {"type": "core.constant", "params": {"signal": "u1", "value": 0.5}},
        "u2": {"type": "core.constant", "params": {"signal": "u2", "value": -0.3}},
        "valves": {"type": "can.valves", "params": bus}}})
    sched = Scheduler(cfg)
    sched.start()
    plugin = sched.slots["valves"].plugin
    plugin.bus.wait_for_remote(10.0)
    for k in range(40):
        sched.step(k)
    print("running", flush=True)
    # the process ends without sched.stop(): only the exit handler can send neutral
""")


def test_neutral_at_process_exit_over_zenoh(tmp_path):
    from tests.drivers.test_zenoh_can import free_port

    port = free_port()
    db = CanDatabase()
    rx = CanReceiver(db, node="Valves")
    bus = can.Bus(interface="zenoh", channel="can0", machine="exit", listen=[f"tcp/127.0.0.1:{port}"])
    try:
        script = tmp_path / "valves_exit.py"
        script.write_text(EXIT_SCRIPT)
        proc = subprocess.run([sys.executable, str(script), str(port)], capture_output=True, text=True, timeout=60,
                              cwd=str(tmp_path))
        assert proc.returncode == 0 and "running" in proc.stdout, proc.stderr
        values = []
        while (msg := bus.recv(0.5)) is not None:
            assert rx.decode(msg.arbitration_id, msg.data, 0.0) == []
            values.append((round(rx.signals["u1"].value, 4), round(rx.signals["u2"].value, 4)))
    finally:
        bus.shutdown()
    assert (0.5, -0.3) in values  # it did drive the valves
    assert values[-1] == (0.0, 0.0)  # and its last word was neutral


def test_on_zenoh_the_valves_frame_heard_in_process_is_rejected_before_decoding_and_still_counted():
    """The sensors' and the valves' buses share a Zenoh channel in one process: the valve frame
    reaches the sensors' bus every tick and is dropped where it is delivered (reject_ids), never
    decoded, and the sensors' report still counts each one as another node's frame."""
    bus = {"interface": "zenoh", "channel": "can0", "bus_options": {"machine": f"rej-{uuid.uuid4().hex[:8]}"}}
    cfg = load_config("RL-80", "bucket-200", overrides={"bus": {"enabled": False}, "plugins": {
        "sensors": {"type": "can.sensors", "params": bus},
        "manual": {"type": "core.manual"},
        "valves": {"type": "can.valves", "params": bus}}})
    sched = Scheduler(cfg)
    sched.start()
    try:
        for k in range(20):
            sched.step(k)
        sensors, valves = sched.slots["sensors"].plugin, sched.slots["valves"].plugin
        sent = valves.report()["frames_sent"]
        assert sent >= 20
        assert sensors.rx.counts.ignored == 0 and sensors.bus.rx_rejected == sent
        assert sensors.report()["ignored"] == sent
    finally:
        sched.stop()


def _wall_clock_like_run(decode_between_ticks: bool):
    """The rig over zenoh for 60 ticks with bad frames and a silent joystick; with
    decode_between_ticks the scheduler's between_ticks runs before each tick, as the wall clock
    does (the frames are taken and decoded there)."""
    channel = f"bt-{uuid.uuid4().hex[:8]}"
    machine = Machine(channel, "zenoh")
    sched = Scheduler(make_config(channel, "zenoh"))
    sched.start()
    sigs = [sched.signals[n] for n in sched.signals.names()]
    trace = []
    try:
        for k in range(60):
            machine.tick(k)
            if k == 10:
                fid, data = machine.tx.encode("LiftPressures", {"p1a": 1e5, "p1b": 1e5})
                machine.bus.send(can.Message(arbitration_id=fid, data=bytes([data[0] ^ 1]) + data[1:], is_extended_id=False))
            if k == 20:
                machine.bus.send(can.Message(arbitration_id=0x555, data=bytes(8), is_extended_id=False))
                machine.bus.send(can.Message(arbitration_id=0x101, is_error_frame=True, is_extended_id=False))
            if k == 30:
                machine.silent.add("JoystickState")
            if k == 45:
                machine.silent.clear()
            if decode_between_ticks:
                sched._between_ticks(k)
                assert sched.slots["sensors"].plugin._taken[0] == k * sched.period  # taken for this tick
            sched.step(k)
            machine.drain_commands()
            trace.append([(s.value, s.stamp, s.valid, s.seq) for s in sigs])
        faults = [(f.tick, f.t, f.plugin, f.code, f.message, f.active) for f in sched.faults.records]
        reports = {n: sched.slots[n].plugin.report() for n in ("sensors", "valves")}
        return trace, faults, reports, machine.commands
    finally:
        sched.stop()
        machine.close()


def test_frames_decoded_between_ticks_give_the_tick_what_decoding_in_it_gives():
    """Values, stamps, validity, faults (tick, time, message), counts and the valve commands."""
    between = _wall_clock_like_run(True)
    assert between == _wall_clock_like_run(False)
    trace, faults, reports, _ = between
    assert {code for _, _, _, code, _, _ in faults} >= {"can.checksum", "can.unknown_id", "can.timeout"}
    assert reports["sensors"]["error_frames"] == 1 and reports["sensors"]["faults"]["can.checksum"] == 1


def test_a_failed_valve_send_raises_can_tx_and_the_next_good_send_clears_it(rig):
    machine, sched = rig
    k = run(machine, sched, 3, 0)
    valves = sched.slots["valves"].plugin

    def broken(*args, **kwargs):
        raise can.CanOperationError("interface down")

    real_send, real_send_frame = valves.bus.send, valves._send_frame
    valves.bus.send = broken  # python-can's send of a can.Message (virtual)
    if real_send_frame != valves._send_message:
        valves._send_frame = broken  # the bus's send_data, picked at configure (zenoh)
    k = run(machine, sched, 2, k)
    assert "can.tx" in active_codes(sched) and valves.report()["send_errors"] == 2
    valves.bus.send, valves._send_frame = real_send, real_send_frame
    run(machine, sched, 2, k)
    assert "can.tx" not in active_codes(sched)
    assert [(f.code, f.active) for f in sched.faults.records if f.code == "can.tx"] == [("can.tx", True), ("can.tx", False)]


def odd_frames_run(interface: str):
    """Ticks of healthy frames, then at tick 5 an error frame, a remote frame and an extended-id
    frame with a sensor frame's id and data: what the sensors driver made of each."""
    channel = f"odd-{uuid.uuid4().hex[:8]}"
    machine = Machine(channel, interface)
    sched = Scheduler(make_config(channel, interface))
    sched.start()
    try:
        for k in range(10):
            machine.tick(k)
            if k == 5:
                fid, data = machine.tx.encode("LiftPressures", {"p1a": 10e5, "p1b": 10e5})
                machine.bus.send(can.Message(arbitration_id=0x101, is_error_frame=True, is_extended_id=False))
                machine.bus.send(can.Message(arbitration_id=fid, is_remote_frame=True, dlc=8, is_extended_id=False))
                machine.bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=True))
            sched.step(k)
            machine.drain_commands()
        report = sched.slots["sensors"].plugin.report()
        faults = sorted((f.tick, f.code, f.message) for f in sched.faults.records)
        return report["error_frames"], faults, sched.signals["p1a"].value
    finally:
        sched.stop()
        machine.close()


def test_error_remote_and_extended_frames_are_read_alike_through_python_can_and_the_zenoh_path():
    # python-can's messages (the virtual bus, as SocketCAN) go through the driver's own mapping to
    # (id, flags, data), the Zenoh bus gives those tuples itself (recv_raw): the same frames must
    # come out the same. The error frame is counted, the remote frame carries no data to decode,
    # and the extended id is not the standard sensor frame it shares a number with
    virtual, zenoh = odd_frames_run("virtual"), odd_frames_run("zenoh")
    assert virtual == zenoh
    error_frames, faults, p1a = virtual
    assert error_frames == 1
    assert p1a == pytest.approx(80e5)  # the healthy frames' pressure: neither odd frame was decoded as it
    assert [code for _, code, _ in faults] == ["can.unknown_id"] and faults[0][0] == 5  # the extended id
