"""python-can over Zenoh: in-process like the virtual bus, and across processes (spawn)."""

from __future__ import annotations

import math
import multiprocessing as mp
import threading
import time

import can
import pytest

from felfw.bus.session import free_port
from felfw.drivers.can_codec import CanDatabase, CanReceiver, CanTransmitter
from felfw.drivers import zenoh_can
from felfw.drivers.zenoh_can import ZenohCanBus, decode_frame, encode_frame

DEG = math.pi / 180


def test_can_bus_factory_finds_the_zenoh_interface_and_buses_share_a_channel():
    a = can.Bus(interface="zenoh", channel="t1", machine="unit")
    b = can.Bus(interface="zenoh", channel="t1", machine="unit")
    other = can.Bus(interface="zenoh", channel="t2", machine="unit")
    try:
        assert isinstance(a, ZenohCanBus)
        a.send(can.Message(arbitration_id=0x123, data=b"\x01\x02\x03", is_extended_id=False))
        got = b.recv(1.0)
        assert got.arbitration_id == 0x123 and bytes(got.data) == b"\x01\x02\x03" and not got.is_extended_id
        assert a.recv(0.05) is None  # a controller does not hear itself
        assert other.recv(0.05) is None  # another channel is another wire
    finally:
        a.shutdown(), b.shutdown(), other.shutdown()


def test_the_receive_queue_is_bounded_and_a_zero_timeout_poll_is_busabc_recv():
    """The FIFO keeps the first rx_queue_size frames and counts the rest; a poll returns the
    frames in order, None when empty, and (BusABC.recv's rule) None for a frame the filters drop."""
    a = can.Bus(interface="zenoh", channel="t3", machine="unit")
    b = can.Bus(interface="zenoh", channel="t3", machine="unit", rx_queue_size=3,
                can_filters=[{"can_id": 0x100, "can_mask": 0x700, "extended": False}])
    try:
        for fid in (0x101, 0x201, 0x102, 0x103, 0x104):
            a.send(can.Message(arbitration_id=fid, data=bytes([fid & 0xFF]), is_extended_id=False))
        assert b.rx_overruns == 2
        got = [b.recv(0.0) for _ in range(4)]
        assert got[0].arbitration_id == 0x101 and bytes(got[0].data) == b"\x01"
        assert got[1] is None  # 0x201 is filtered: the poll ends there, as BusABC.recv(0) does
        assert got[2].arbitration_id == 0x102 and got[3] is None  # 0x103 and 0x104 overran
        a.send(can.Message(arbitration_id=0x105, data=b"\x05", is_extended_id=False))
        assert b.recv(1.0).arbitration_id == 0x105  # a blocking recv is python-can's
    finally:
        a.shutdown(), b.shutdown()


def _bus_pair(port: int, **b_kwargs):
    """Two buses of one channel on two sessions of this process (listen / connect: other options,
    another session), so Zenoh carries the frames between them as between two processes."""
    a = can.Bus(interface="zenoh", channel="r1", machine="unit", listen=[f"tcp/127.0.0.1:{port}"])
    b = can.Bus(interface="zenoh", channel="r1", machine="unit", connect=[f"tcp/127.0.0.1:{port}"], **b_kwargs)
    assert a.wait_for_remote(10.0) and b.wait_for_remote(10.0)
    return a, b


def _send_ids(bus, ids) -> None:
    for fid in ids:
        bus.send(can.Message(arbitration_id=fid, data=bytes([fid & 0xFF]), is_extended_id=False))


def test_frames_from_another_session_wait_in_zenoh_until_a_bus_of_the_channel_is_used():
    """No Python runs on a Zenoh thread per frame: the frames sit in the channel's ring until this
    process receives (in order) or sends (a bus that only sends still counts its overruns)."""
    a, b = _bus_pair(free_port(), rx_queue_size=3)
    try:
        _send_ids(a, range(0x100, 0x105))
        time.sleep(0.3)
        assert b._rx.empty() and b.rx_overruns == 0  # nothing moved them: they wait in Zenoh
        assert [b.recv(0.0).arbitration_id for _ in range(3)] == [0x100, 0x101, 0x102]
        assert b.recv(0.0) is None and b.rx_overruns == 2  # the queue held 3 when the poll moved them
        _send_ids(a, range(0x110, 0x115))
        time.sleep(0.3)
        _send_ids(b, [0x7FF])  # a send moves them too
        assert b.rx_overruns == 4 and b.recv(0.0).arbitration_id == 0x110
        threading.Timer(0.1, _send_ids, (a, [0x120])).start()
        assert [b.recv(0.0).arbitration_id for _ in range(2)] == [0x111, 0x112]
        assert b.recv(2.0).arbitration_id == 0x120  # a blocking recv sees a frame that arrives while it waits
        assert b.rx_ring_full == 0
    finally:
        a.shutdown(), b.shutdown()


def test_after_a_prefetch_the_poll_and_the_send_leave_the_ring_alone():
    """zenoh-python releases the GIL in every look at the ring: a driver that prefetched before its
    tick reads what that took, and a frame arriving after it waits for the next look."""
    a, b = _bus_pair(free_port())
    try:
        _send_ids(a, [0x300, 0x301])
        time.sleep(0.3)
        b.prefetch()  # before the tick: both move to the queue
        _send_ids(a, [0x302])  # arrives after the prefetch
        time.sleep(0.3)
        _send_ids(b, [0x7FF])  # a send of the prefetching process does not look either
        assert [b.recv(0.0).arbitration_id for _ in range(2)] == [0x300, 0x301]
        assert b.recv(0.0) is None  # the tick's poll ends with what the prefetch took
        assert b.recv(0.0).arbitration_id == 0x302  # the next poll (no prefetch since) looks at the ring
    finally:
        a.shutdown(), b.shutdown()


def test_a_send_looks_at_the_ring_only_every_send_drain_s(monkeypatch):
    """Each look releases the GIL: a burst of sends must not look once per frame."""
    a, b = _bus_pair(free_port())
    monkeypatch.setattr(zenoh_can, "SEND_DRAIN_S", 3600.0)
    try:
        assert b.recv(0.0) is None  # a look: the clock of the last drain starts
        _send_ids(a, [0x400])
        time.sleep(0.3)
        _send_ids(b, [0x7FF, 0x7FE])
        assert b._rx.empty()  # the sends left 0x400 in the ring
        monkeypatch.setattr(zenoh_can, "SEND_DRAIN_S", 0.0)
        _send_ids(b, [0x7FD])
        assert not b._rx.empty() and b.recv(0.0).arbitration_id == 0x400
    finally:
        a.shutdown(), b.shutdown()


def test_a_full_ring_keeps_the_newest_frames_and_is_counted(monkeypatch):
    monkeypatch.setattr(zenoh_can, "RX_RING_FRAMES", 8)
    a, b = _bus_pair(free_port())
    try:
        _send_ids(a, range(0x200, 0x214))
        time.sleep(0.3)
        got = []
        while (msg := b.recv(0.0)) is not None:
            got.append(msg.arbitration_id)
        assert got == list(range(0x20C, 0x214)) and b.rx_ring_full == 1
    finally:
        a.shutdown(), b.shutdown()


class _Wire:
    """A publisher stand-in: records puts; blocks while `hold` is clear; fails while `fail` is set."""

    def __init__(self) -> None:
        self.hold, self.fail, self.got = threading.Event(), threading.Event(), []
        self.hold.set()

    def put(self, payload: bytes) -> None:
        self.hold.wait()
        if self.fail.is_set():
            raise RuntimeError("session closed")
        self.got.append(payload)


def _wait_until(cond, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.005)


def test_the_transmit_fifo_keeps_order_reports_a_failed_put_and_makes_a_sender_wait(monkeypatch):
    monkeypatch.setattr(zenoh_can, "TX_QUEUE_FRAMES", 4)
    wire = _Wire()
    tx = zenoh_can._Transmitter(wire, "unit")
    try:
        for k in range(50):
            tx.send(bytes([k]))
        _wait_until(lambda: len(wire.got) == 50)
        wire.hold.clear()  # the wire stalls: the thread sits in one put, four frames wait
        tx.send(b"\xf0")
        time.sleep(0.05)
        for k in range(4):
            tx.send(bytes([0xf1 + k]))
        late = threading.Thread(target=tx.send, args=(b"\xf5",))
        late.start()
        late.join(0.2)
        assert late.is_alive()  # a full queue holds the sender back, as the blocking put did
        wire.hold.set()
        late.join(2.0)
        assert not late.is_alive()
        _wait_until(lambda: len(wire.got) == 56)
        wire.fail.set()
        tx.send(b"\xf6")
        _wait_until(lambda: tx.error is not None)
        with pytest.raises(can.CanOperationError, match="session closed"):
            tx.send(b"\xf7")  # the failed put is the next send's error, once
        wire.fail.clear()
        tx.send(b"\xf8")
    finally:
        tx.close()  # puts what is queued, then stops
    assert wire.got == [bytes([k]) for k in range(50)] + [bytes([0xf0 + k]) for k in range(6)] + [b"\xf8"]
    with pytest.raises(can.CanOperationError, match="closed"):
        tx.send(b"\x00")


class _Matched:
    def __init__(self) -> None:
        self.matched = False

    def close(self) -> None:
        pass


def test_with_nobody_listening_remotely_a_frame_is_put_in_the_senders_thread():
    wire, remote = _Wire(), _Matched()
    tx = zenoh_can._Transmitter(wire, "unit", remote)
    try:
        tx.send(b"\x01")
        assert wire.got == [b"\x01"]  # already put: no hand-over
        remote.matched = True
        wire.hold.clear()
        tx.send(b"\x02")
        _wait_until(lambda: tx._queue.empty())  # the transmit thread took it and waits on the wire
        tx.send(b"\x03")
        assert wire.got == [b"\x01"]  # both handed over
        remote.matched = False
        tx.send(b"\x04")  # something is queued: behind it, not around it
        wire.hold.set()
        _wait_until(lambda: len(wire.got) == 4)
        assert wire.got == [b"\x01", b"\x02", b"\x03", b"\x04"]
    finally:
        tx.close()


def test_frame_payload_roundtrip_keeps_flags_and_rejects_garbage():
    msg = can.Message(arbitration_id=0x18FF0102, is_extended_id=True, data=bytes(range(12)), is_fd=True,
                      bitrate_switch=True)
    back = decode_frame(encode_frame(msg), "x")
    assert back.arbitration_id == 0x18FF0102 and back.is_extended_id and back.is_fd and back.bitrate_switch
    assert bytes(back.data) == bytes(range(12))
    assert decode_frame(b"\x00" * 5, "x") is None
    assert decode_frame(b"\x00" * 14 + bytes(65), "x") is None


def test_a_standard_data_frame_decodes_to_the_message_every_flag_spelled_out_gives():
    """decode_frame's shortcut for a frame without flags (python-can's defaults) builds the same
    message as the constructor with every flag given: a standard data frame, not extended."""
    attrs = ("arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame", "is_fd", "bitrate_switch",
             "error_state_indicator", "dlc", "channel", "is_rx")
    for arb_id, data in ((0x101, bytes(range(8))), (0x7FF, b""), (0x0, b"\xff" * 3)):
        back = decode_frame(encode_frame(can.Message(arbitration_id=arb_id, is_extended_id=False, data=data)), "x")
        ref = can.Message(arbitration_id=arb_id, is_extended_id=False, is_remote_frame=False, is_error_frame=False,
                          is_fd=False, bitrate_switch=False, error_state_indicator=False, dlc=len(data), data=data,
                          channel="x", is_rx=True)
        assert [getattr(back, a) for a in attrs] == [getattr(ref, a) for a in attrs]
        assert bytes(back.data) == data and not back.is_extended_id


def _plant_side(port: int, n: int, ready, done) -> None:
    """Another process: the sensors. Sends n angle frames with the DBC codec, then echoes the
    valve command it receives back as a frame with id + 1."""
    bus = can.Bus(interface="zenoh", channel="can0", machine="xproc", listen=[f"tcp/127.0.0.1:{port}"])
    try:
        ready.set()
        if not bus.wait_for_remote(10.0):
            return
        tx = CanTransmitter(CanDatabase(), node="AngleSensors")
        for k in range(n):
            fid, data = tx.encode("BoomToolAngles", {"theta1": (60 + 0.1 * k) * DEG, "theta2": -5 * DEG})
            bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
        cmd = bus.recv(10.0)
        if cmd is not None:
            bus.send(can.Message(arbitration_id=cmd.arbitration_id + 1, data=cmd.data, is_extended_id=False))
        done.wait(10.0)
    finally:
        bus.shutdown()


def test_cross_process_sensor_frames_arrive_complete_in_order_and_checked():
    ctx = mp.get_context("spawn")
    port, n = free_port(), 400
    ready, done = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_plant_side, args=(port, n, ready, done), daemon=True)
    proc.start()
    try:
        assert ready.wait(30.0)
        bus = can.Bus(interface="zenoh", channel="can0", machine="xproc", connect=[f"tcp/127.0.0.1:{port}"])
        try:
            rx = CanReceiver(CanDatabase())
            theta1 = []
            while len(theta1) < n:
                msg = bus.recv(10.0)
                assert msg is not None, f"only {len(theta1)} of {n} frames arrived"
                assert rx.decode(msg.arbitration_id, msg.data, t=0.0) == []
                theta1.append(rx.signals["theta1"].value / DEG)
            assert rx.counts.lost == 0 and rx.counts.frames == n
            assert max(abs(v - (60 + 0.1 * k)) for k, v in enumerate(theta1)) < 0.006
            fid, data = CanTransmitter(CanDatabase(), node="FELFW").encode("ValveCommand", {"u1": 0.25, "u2": -0.5})
            bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
            echo = bus.recv(10.0)
            assert echo is not None and echo.arbitration_id == fid + 1 and bytes(echo.data) == data
        finally:
            bus.shutdown()
    finally:
        done.set()
        proc.join(15.0)
        if proc.is_alive():
            proc.kill()
    assert proc.exitcode == 0


def test_rejected_ids_are_dropped_at_delivery_and_the_poll_goes_on():
    """reject_ids drops standard data frames before they are queued (unlike can_filters, a rejected
    frame does not end a zero-timeout poll), counts them, and lets error and extended frames pass."""
    a = can.Bus(interface="zenoh", channel="t9", machine="unit")
    b = can.Bus(interface="zenoh", channel="t9", machine="unit")
    try:
        b.reject_ids({0x201})
        for msg in (can.Message(arbitration_id=0x201, data=b"\x01", is_extended_id=False),
                    can.Message(arbitration_id=0x101, data=b"\x02", is_extended_id=False),
                    can.Message(arbitration_id=0x201, data=b"\x03", is_extended_id=True),
                    can.Message(arbitration_id=0x201, data=b"\x04", is_extended_id=False, is_error_frame=True)):
            a.send(msg)
        got = [b.recv(0.0) for _ in range(4)]
        assert [(m.arbitration_id, bytes(m.data)) for m in got[:3]] == [(0x101, b"\x02"), (0x201, b"\x03"), (0x201, b"\x04")]
        assert got[1].is_extended_id and got[2].is_error_frame and got[3] is None
        assert b.rx_rejected == 1
        b.reject_ids(())
        a.send(can.Message(arbitration_id=0x201, data=b"\x05", is_extended_id=False))
        assert b.recv(0.0).arbitration_id == 0x201 and b.rx_rejected == 1
    finally:
        a.shutdown(), b.shutdown()


def _as_raw(msg):
    flags = ((zenoh_can.FLAG_EXTENDED if msg.is_extended_id else 0) | (zenoh_can.FLAG_REMOTE if msg.is_remote_frame else 0)
             | (zenoh_can.FLAG_ERROR if msg.is_error_frame else 0) | (zenoh_can.FLAG_FD if msg.is_fd else 0))
    return msg.arbitration_id, flags, bytes(msg.data)


def test_recv_raw_gives_the_frames_a_zero_timeout_poll_gives_up_to_the_first_none():
    """The same frames in the same order as recv(0.0) called until it returns None, with the
    queue's bound, the filters (a filtered frame ends the poll), error, remote and extended frames
    and the bound on how many; the prefetch's rule holds for both (one poll ends with its frames)."""
    frames = [can.Message(arbitration_id=0x101, data=b"\x01\x02", is_extended_id=False),
              can.Message(arbitration_id=0x18FF0102, data=bytes(8), is_extended_id=True),
              can.Message(arbitration_id=0x102, is_error_frame=True, is_extended_id=False),
              can.Message(arbitration_id=0x103, is_remote_frame=True, dlc=4, is_extended_id=False),
              can.Message(arbitration_id=0x104, data=b"", is_extended_id=False),
              can.Message(arbitration_id=0x201, data=b"\x09", is_extended_id=False),  # filtered below
              can.Message(arbitration_id=0x105, data=b"\x05" * 8, is_extended_id=False)]
    flt = [{"can_id": 0x100, "can_mask": 0x700, "extended": False}, {"can_id": 0, "can_mask": 0, "extended": True}]
    results = {}
    for how in ("recv", "raw"):
        a = can.Bus(interface="zenoh", channel=f"raw-{how}", machine="unit")
        b = can.Bus(interface="zenoh", channel=f"raw-{how}", machine="unit", rx_queue_size=6, can_filters=flt)
        c = can.Bus(interface="zenoh", channel=f"raw-{how}", machine="unit")  # no filters
        try:
            for m in frames:
                a.send(m)
            polls = []
            for bus in (b, b, c, c):
                if how == "recv":
                    got = []
                    while len(got) < 5 and (m := bus.recv(0.0)) is not None:
                        got.append(_as_raw(m))
                else:
                    got = bus.recv_raw(5)
                polls.append(got)
            results[how] = (polls, b.rx_overruns, c.rx_overruns)
        finally:
            a.shutdown(), b.shutdown(), c.shutdown()
    polls, b_over, c_over = results["raw"]
    assert results["raw"] == results["recv"]
    assert b_over == 1 and c_over == 0  # 7 frames, b holds 6
    assert [f[0] for f in polls[0]] == [0x101, 0x18FF0102, 0x102, 0x103, 0x104]  # the bound of 5
    assert polls[1] == []  # 0x201 is filtered: the poll ends there
    assert [f[0] for f in polls[2]] == [0x101, 0x18FF0102, 0x102, 0x103, 0x104] and [f[0] for f in polls[3]] == [0x201, 0x105]
    assert polls[0][2][1] == zenoh_can.FLAG_ERROR and polls[0][3][1] == zenoh_can.FLAG_REMOTE


def test_send_data_puts_the_payload_send_puts_and_refuses_what_send_refuses():
    a = can.Bus(interface="zenoh", channel="sd1", machine="unit")
    b = can.Bus(interface="zenoh", channel="sd1", machine="unit")
    try:
        a.send(can.Message(arbitration_id=0x210, data=b"\x01\x02\x03", is_extended_id=False))
        a.send_data(0x210, b"\x01\x02\x03")
        first, second = b._rx.get_nowait()[0], b._rx.get_nowait()[0]
        assert first[8:] == second[8:] and len(first) == len(second)  # all but the send's time stamp
        with pytest.raises(can.CanOperationError, match="at most 64"):
            a.send_data(0x210, bytes(65))
    finally:
        a.shutdown(), b.shutdown()
    with pytest.raises(can.CanOperationError, match="shut down"):
        a.send_data(0x210, b"\x01")
