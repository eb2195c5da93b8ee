"""A python-can bus carried over Zenoh: `can.Bus(interface="zenoh", channel="can0", ...)`.

Registered under the `can.interface` entry point group (pyproject.toml). Every frame is one Zenoh
sample on `fel/{machine}/can/{channel}`, so the simulator and the firmware in different processes
(or hosts) share a CAN channel as if on one wire, and the firmware's drivers run the same code as on
SocketCAN. Payload (little-endian, 14 + n bytes):

    offset size type    field
    0      8    float64 timestamp of the sender (s, time.time())
    8      4    uint32  arbitration id
    12     1    uint8   flags: 1 extended id, 2 remote, 4 error frame, 8 CAN FD, 16 BRS, 32 ESI
    13     1    uint8   dlc
    14     n    bytes   data (n <= 64)

Buses of one process share one Zenoh session per set of connection options (opening a session per
bus would fight over listen ports); frames between buses of the same process are handed over in
memory, and Zenoh carries them to other processes only (publisher destination and subscriber origin
REMOTE), so a bus never hears its own frames unless it asks for them (receive_own_messages=True),
like a real controller. The receive queue is bounded like a controller's FIFO: overruns are counted.

While a bus in another process listens, a frame for it is put by the channel's transmit thread,
in send order, like a CAN controller's transmit FIFO: `send` hands the payload over instead of
making the express put itself (~25 µs of the sender's thread, and the GIL handed to any thread
that waits for it meanwhile: the firmware's loop thread waited there in every tick). A put that
failed is raised by the next `send` (CanOperationError). With TX_QUEUE_FRAMES unsent, `send`
waits for room as the put it replaces waited (congestion control BLOCK), so a sender faster than
the link is slowed down, never refused, and a stalled link cannot pile up stale valve commands.
Shutting the channel down and the exit handler put what is queued first (the valves' neutral
frame at exit goes out). With nobody listening in another process, `send` puts in its own thread
(~2 µs: an in-process simulation on the stepped clock is not slowed by the hand-over).

Frames from other processes wait in Zenoh (a RingChannel of RX_RING_FRAMES per channel, in Rust)
until a bus of the channel in this process receives or sends: that thread moves them into the
buses' receive queues. No Python callback runs per frame, so no Zenoh thread takes the GIL from
the firmware's loop (600 frames/s of the standard sensors, each a GIL hand-over in the tick it
arrived in). A ring, not a FifoChannel: a full FIFO blocks Zenoh's receiving thread, which holds
back the sender in the other process (congestion control BLOCK): a stalled firmware would stall
the plant. A ring drops its oldest frames instead; that happens only when no bus of the channel
was used while RX_RING_FRAMES arrived, and a drain that finds the ring full counts it
(`rx_ring_full`: frames may have been lost there).

zenoh-python releases the GIL in every `try_recv` (even on an empty ring), and a thread waiting
for it then runs before the caller continues: a look at the ring inside a tick is a place where
the tick can be held up. A driver that prefetches (ZenohCanBus.prefetch, from the scheduler's
between_ticks, just before the deadline) takes the ring's frames there; its poll in the tick then
does not look at the ring again (frames that arrive in the last ~0.3 ms before the deadline are
read in the next tick, as if the bus had been sampled that much earlier). Without a prefetch (a
stepped run, an overrun tick), the poll looks at the ring as above. A send looks at it at most
every SEND_DRAIN_S, and not while a driver prefetches: a look per send let other threads run
between the frames of one burst (the bench's feeder sends six a tick, with ~50 bus samples a
tick arriving as callbacks), which spread the burst over the receiver's sampling instant.

A bus can reject standard data frames by id when they are delivered (`reject_ids`, counted in
`rx_rejected`), before a message is built: the sensors' bus of the firmware hears the valves'
frame in-process every tick and would decode it only to count it as another node's. Unlike
python-can's `can_filters` (an accept list, tested in `recv`, where a filtered frame ends a
zero-timeout poll), a rejected frame never enters the queue, as with a controller's acceptance
filter; error and remote frames always pass.

The receive queue is a `queue.SimpleQueue` (a put and a get ~0.1 µs, against ~1.9 µs for a
`queue.Queue`), its bound checked by its size, and `recv` with a zero timeout (a driver draining
its frames each tick) skips BusABC.recv's clock reads and the queue's Empty exception. A blocking
`recv` is python-can's loop over a wait that looks at the ring every RX_POLL_S (a frame from
another process is seen within that; one from this process at once).

The queue holds each frame's payload and arrival time, not a `can.Message`: the message is built
when it is received (the valves' bus, which only sends, holds 4096 frames of the sensors without
building one). A driver that polls all of a tick's frames can take them without messages at all:
`recv_raw(n)` gives what n zero-timeout recvs would (up to the first None) as (id, flags, data)
from the payloads, and `send_data(id, data)` sends a standard data frame without building one.
"""

from __future__ import annotations

import atexit
import json
import logging
import math
import queue
import struct
import threading
import time
from typing import Any

import can

from felfw.bus.keys import can_key
from felfw.bus.session import MatchFlag, undeclare_quietly, wait_for
from felfw.errors import ConfigError

FRAME_HEADER = struct.Struct("<dIBB")
FRAME_ID = struct.Struct("<I")  # the arbitration id, at offset 8 of the header
FLAG_EXTENDED, FLAG_REMOTE, FLAG_ERROR, FLAG_FD, FLAG_BRS, FLAG_ESI = 1, 2, 4, 8, 16, 32
NOT_STANDARD_DATA = FLAG_EXTENDED | FLAG_REMOTE | FLAG_ERROR  # frames reject_ids never drops
ENCODING_SCHEMA = "felfw/can/v1"
CAN_BUS_LOG = logging.getLogger("can.bus")  # where BusABC.recv logs each received frame
# unsent frames a channel holds before send waits (socketcan's default txqueuelen is 10): small,
# so a stalled link cannot pile up seconds of stale valve commands to deliver when it recovers
TX_QUEUE_FRAMES = 32
TX_FLUSH_S = 2.0  # how long closing a channel waits for its queued frames to be put
TX_WAIT_POLL_S = 0.0002  # a sender waiting for room in a full transmit queue looks again after this (s)
RX_RING_FRAMES = 8192  # frames from other processes Zenoh holds per channel until a bus here takes them (~13 s
# of the standard sensors' 600 frames/s)
RX_POLL_S = 0.001  # a blocking recv looks at the ring this often (s)
PREFETCH_HOLD_S = 0.5  # a send leaves the ring to a prefetch made within this long (s)
SEND_DRAIN_S = 0.05  # a bus that only sends empties the ring this often (s): far within RX_RING_FRAMES


def encode_frame(msg: can.Message) -> bytes:
    flags = ((FLAG_EXTENDED if msg.is_extended_id else 0) | (FLAG_REMOTE if msg.is_remote_frame else 0)
             | (FLAG_ERROR if msg.is_error_frame else 0) | (FLAG_FD if msg.is_fd else 0)
             | (FLAG_BRS if msg.bitrate_switch else 0) | (FLAG_ESI if msg.error_state_indicator else 0))
    data = bytes(msg.data or b"")
    return FRAME_HEADER.pack(msg.timestamp or time.time(), msg.arbitration_id, flags, msg.dlc) + data


def is_frame(payload: bytes) -> bool:
    """The payload's length is a frame's: the header and at most 64 data bytes."""
    return FRAME_HEADER.size <= len(payload) <= FRAME_HEADER.size + 64


def decode_frame(payload: bytes, channel: str, received_s: float | None = None) -> can.Message | None:
    """The message of a payload, None if it is not one (too short, data longer than 64 bytes).
    Its timestamp is `received_s` (time.time() when the payload arrived), now if not given."""
    if not is_frame(payload):
        return None
    stamp, arb_id, flags, dlc = FRAME_HEADER.unpack_from(payload)
    data = payload[FRAME_HEADER.size:]
    if received_s is None:
        received_s = time.time()
    if not flags:  # a standard data frame, nearly every frame of the bus: python-can's defaults (False) for the flags
        return can.Message(timestamp=received_s, arbitration_id=arb_id, is_extended_id=False, dlc=dlc, data=data,
                           channel=channel, is_rx=True)
    return can.Message(timestamp=received_s, arbitration_id=arb_id, is_extended_id=bool(flags & FLAG_EXTENDED),
                       is_remote_frame=bool(flags & FLAG_REMOTE), is_error_frame=bool(flags & FLAG_ERROR),
                       is_fd=bool(flags & FLAG_FD), bitrate_switch=bool(flags & FLAG_BRS),
                       error_state_indicator=bool(flags & FLAG_ESI), dlc=dlc, data=data, channel=channel, is_rx=True)


class _Transmitter:
    """A channel's transmit FIFO: one thread puts the queued payloads in order. `remote` tells
    whether a bus in another process listens (felfw.bus.session.MatchFlag); None: always queue."""

    def __init__(self, publisher, name: str, remote=None) -> None:
        self._put = publisher.put
        self._remote = remote
        self._queue: queue.SimpleQueue[bytes | None] = queue.SimpleQueue()
        self.error: str | None = None  # the last failed put, until a send reports it
        # Thread.is_alive() is four Python calls and a lock: read for every send, so the thread
        # says itself when it ends
        self._running = True
        self._thread = threading.Thread(target=self._run, name=f"felfw-can-tx-{name}", daemon=True)
        self._thread.start()

    def send(self, payload: bytes) -> None:
        """Queue a payload (waiting while TX_QUEUE_FRAMES are unsent), or put it here when nobody
        in another process listens and nothing is queued."""
        error = self.error
        if error is not None:
            self.error = None
            raise can.CanOperationError(f"an earlier frame was not sent: {error}")
        if not self._running:
            raise can.CanOperationError("the channel is closed")
        if self._remote is not None and not self._remote.matched and self._queue.empty():
            self._put(payload)
            return
        while self._queue.qsize() >= TX_QUEUE_FRAMES and self._running:
            time.sleep(TX_WAIT_POLL_S)  # lets the transmit thread have the GIL
        self._queue.put(payload)

    def _run(self) -> None:
        try:
            while (payload := self._queue.get()) is not None:
                try:
                    self._put(payload)
                except Exception as exc:  # a closed session, a transport error: reported by the next send
                    self.error = str(exc) or type(exc).__name__
        finally:
            self._running = False

    def close(self) -> None:
        """Put what is queued, then stop (at most TX_FLUSH_S); never raises."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join(TX_FLUSH_S)
        if self._remote is not None:
            self._remote.close()


class _Channel:
    """One CAN channel of a shared session: its buses, publisher, transmit FIFO and the ring
    (Zenoh's) that holds the frames from other processes until `drain` moves them to the buses."""

    __slots__ = ("buses", "publisher", "subscriber", "tx", "_take", "_lock", "ring_full", "prefetched", "prefetch_s",
                 "drain_s")

    def __init__(self, publisher, subscriber, tx: _Transmitter) -> None:
        self.buses: list[ZenohCanBus] = []  # copy on write: readers iterate without the lock
        self.publisher = publisher
        self.subscriber = subscriber
        self.tx = tx
        self._take = subscriber.try_recv
        self._lock = threading.Lock()  # one drainer at a time keeps the frames in order
        self.ring_full = 0  # drains that found the ring full (its oldest frames may have been dropped)
        self.prefetched = False  # a prefetch drained the ring since a poll last found its queue empty
        self.prefetch_s = -math.inf  # time.monotonic() of the last prefetch
        self.drain_s = -math.inf  # ... and of the last drain

    def prefetch(self) -> None:
        self.drain()
        self.prefetched = True
        self.prefetch_s = time.monotonic()

    def send_drain(self) -> None:
        """A send's look at the ring: none within SEND_DRAIN_S of the last drain, nor while a
        driver prefetches (it did within PREFETCH_HOLD_S)."""
        now = time.monotonic()
        if now - self.drain_s > SEND_DRAIN_S and now - self.prefetch_s > PREFETCH_HOLD_S:
            self.drain()

    def drain(self) -> None:
        """Every frame waiting in the ring to every bus's receive queue (in the calling thread)."""
        with self._lock:
            self.drain_s = time.monotonic()
            sample = self._take()
            if sample is None:  # the usual call: ~0.1 µs
                return
            taken = 0
            buses = self.buses
            while sample is not None:
                payload = sample.payload.to_bytes()
                for bus in buses:
                    bus._deliver_payload(payload)
                taken += 1
                sample = self._take()
            if taken >= RX_RING_FRAMES:
                self.ring_full += 1

    def close(self) -> None:
        self.tx.close()
        undeclare_quietly(self.subscriber, self.publisher)


class _SharedSession:
    """One Zenoh session of this process for a set of options, and its CAN channels."""

    _registry: dict[str, "_SharedSession"] = {}
    _registry_lock = threading.Lock()

    def __init__(self, options_key: str, conf) -> None:
        import zenoh

        from felfw.bus.session import open_session

        self.options_key = options_key
        self.session = open_session(conf)
        self.lock = threading.Lock()
        self.channels: dict[str, _Channel] = {}
        self.users = 0
        self._zenoh = zenoh

    @classmethod
    def acquire(cls, options: dict[str, Any]) -> "_SharedSession":
        from felfw.bus.session import make_config

        key = json.dumps(options, sort_keys=True)
        with cls._registry_lock:
            shared = cls._registry.get(key)
            if shared is None:
                if not cls._registry:
                    # A process whose callback subscriber's session is still open hangs at exit:
                    # close what is left. Registered before any user of the bus registers its own
                    # exit handler (valves to neutral), so it runs after them.
                    atexit.register(cls.close_all)
                conf = make_config(options["mode"], options["listen"], options["connect"],
                                   options["multicast_scouting"], options["zenoh_config"])
                shared = cls(key, conf)
                cls._registry[key] = shared
            shared.users += 1
            return shared

    @classmethod
    def close_all(cls) -> None:
        with cls._registry_lock:
            sessions = list(cls._registry.values())
            cls._registry.clear()
        for shared in sessions:
            shared.users = 0
            for ch in list(shared.channels.values()):
                ch.tx.close()  # the frames sent by exit handlers (valves to neutral) first
            try:
                shared.session.close()
            except Exception:  # at exit: nothing may raise
                pass

    def release(self) -> None:
        with self._registry_lock:
            self.users -= 1
            if self.users > 0:
                return
            self._registry.pop(self.options_key, None)
        try:
            self.session.close()
        except Exception:  # closing at exit must not raise
            pass

    def attach(self, key: str, bus: "ZenohCanBus") -> _Channel:
        z = self._zenoh
        with self.lock:
            ch = self.channels.get(key)
            if ch is None:
                publisher = self.session.declare_publisher(
                    key, encoding=z.Encoding.APPLICATION_OCTET_STREAM.with_schema(ENCODING_SCHEMA),
                    congestion_control=z.CongestionControl.BLOCK, priority=z.Priority.REAL_TIME, express=True,
                    reliability=z.Reliability.RELIABLE, allowed_destination=z.Locality.REMOTE)
                subscriber = self.session.declare_subscriber(key, z.handlers.RingChannel(RX_RING_FRAMES),
                                                             allowed_origin=z.Locality.REMOTE)
                tx = _Transmitter(publisher, key.rsplit("/", 1)[-1], MatchFlag(publisher))
                ch = self.channels[key] = _Channel(publisher, subscriber, tx)
            ch.buses = ch.buses + [bus]
            return ch

    def detach(self, key: str, bus: "ZenohCanBus") -> None:
        with self.lock:
            ch = self.channels.get(key)
            if ch is None:
                return
            ch.buses = [b for b in ch.buses if b is not bus]
            if not ch.buses:
                ch.close()
                del self.channels[key]

    def send(self, ch: _Channel, sender: "ZenohCanBus", payload: bytes) -> None:
        ch.send_drain()  # a bus that only sends keeps the ring from filling
        for bus in ch.buses:
            if bus is not sender or bus.receive_own_messages:
                bus._deliver_payload(payload)
        ch.tx.send(payload)

    def remote_matching(self, key: str) -> bool:
        ch = self.channels.get(key)
        return bool(ch and ch.publisher.matching_status.matching)


def _standard_frame(arbitration_id: int, data: bytes) -> bytes:
    """encode_frame() of a data frame with a standard id and no flags, stamped now."""
    return FRAME_HEADER.pack(time.time(), arbitration_id, 0, len(data)) + data


class ZenohCanBus(can.BusABC):
    """python-can bus over Zenoh.

    kwargs (also from python-can config files): machine ("demo"), mode ("peer" | "client"),
    listen / connect (lists of Zenoh endpoints, or one string), multicast_scouting (False),
    zenoh_config (a JSON5 file that replaces the above), receive_own_messages (False),
    rx_queue_size (frames held for recv before the oldest are dropped, 4096).
    """

    def __init__(self, channel: Any = "can0", can_filters=None, machine: str = "demo", mode: str = "peer",
                 listen: Any = None, connect: Any = None, multicast_scouting: bool = False,
                 zenoh_config: str | None = None, receive_own_messages: bool = False,
                 rx_queue_size: int = 4096, **kwargs: Any) -> None:
        channel = str(channel)
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)
        if rx_queue_size < 1:
            raise ConfigError(f"zenoh CAN bus {channel}: rx_queue_size = {rx_queue_size}: expected >= 1")
        self.key = can_key(machine, channel)
        self.channel = channel
        self.channel_info = f"Zenoh CAN channel {self.key}"
        self.receive_own_messages = bool(receive_own_messages)
        self.rx_overruns = 0
        self.rx_rejected = 0  # frames reject_ids dropped at delivery
        self._reject: frozenset[int] = frozenset()
        # (payload, time.time() at delivery): the message is built when it is received (a bus that
        # only sends, as the valves' does, holds its queue's frames without building any)
        self._rx: queue.SimpleQueue[tuple[bytes, float]] = queue.SimpleQueue()
        self._rx_size = rx_queue_size
        options = {"mode": mode, "listen": _as_list(listen), "connect": _as_list(connect),
                   "multicast_scouting": bool(multicast_scouting), "zenoh_config": zenoh_config}
        self._shared = _SharedSession.acquire(options)
        try:
            self._channel = self._shared.attach(self.key, self)
        except Exception:
            self._shared.release()
            raise

    def prefetch(self) -> None:
        """Move the frames waiting in Zenoh for this channel into the receive queues now (a
        driver calls it before its tick, so the poll in the tick finds them decoded)."""
        self._channel.prefetch()

    @property
    def rx_ring_full(self) -> int:
        """Times the channel's ring from other processes was found full (frames may have been lost)."""
        return self._channel.ring_full

    def reject_ids(self, ids) -> None:
        """Drop standard data frames with these arbitration ids when they are delivered (from now
        on; an empty set: none), before a message is built or the queue's bound is counted."""
        self._reject = frozenset(int(i) for i in ids)

    def _deliver_payload(self, payload: bytes) -> None:
        if self._reject and len(payload) >= FRAME_HEADER.size and not payload[12] & NOT_STANDARD_DATA \
                and FRAME_ID.unpack_from(payload, 8)[0] in self._reject:
            self.rx_rejected += 1
            return
        if not is_frame(payload):  # not a frame: nothing to receive
            return
        if self._rx.qsize() >= self._rx_size:  # full: the frame is dropped
            self.rx_overruns += 1
            return
        self._rx.put((payload, time.time()))

    def _refill(self) -> bool:
        """For a zero-timeout recv that found the queue empty (one reader per bus: nothing takes a
        frame between the check and the get): the ring's frames to the queue, unless a prefetch
        drained the ring just before this tick (the poll ends there). True if a frame is queued now."""
        ch = self._channel
        if ch.prefetched:
            ch.prefetched = False
            return False
        ch.drain()
        return not self._rx.empty()

    def _accepted(self, msg: can.Message) -> bool:
        """BusABC.recv's test of a received message (the filters), and its log line."""
        if self._matches_filters(msg):
            if CAN_BUS_LOG.isEnabledFor(self.RECV_LOGGING_LEVEL):
                CAN_BUS_LOG.log(self.RECV_LOGGING_LEVEL, "Received: %s", msg)
            return True
        return False

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """BusABC.recv; a zero (or negative) timeout returns what BusABC.recv would (the next
        frame if it passes the filters, else None) without its loop."""
        if timeout is None or timeout > 0:
            return super().recv(timeout)
        rx = self._rx
        if rx.empty() and not self._refill():
            return None
        payload, received_s = rx.get_nowait()
        msg = decode_frame(payload, self.channel, received_s)
        return msg if self._accepted(msg) else None

    def recv_raw(self, most: int) -> list[tuple[int, int, bytes]]:
        """What up to `most` calls of recv(timeout=0) return before the first None, each as
        (arbitration id, flags (FLAG_*), data) read from the payload, without a can.Message (a
        driver that polls every frame of a tick: ~6 a tick). The filters and the log line are
        recv's; whether the log is on is looked up once per call."""
        rx, out = self._rx, []
        check = self._filters is not None or CAN_BUS_LOG.isEnabledFor(self.RECV_LOGGING_LEVEL)
        while len(out) < most:
            if rx.empty() and not self._refill():
                break
            payload, received_s = rx.get_nowait()
            if check and not self._accepted(decode_frame(payload, self.channel, received_s)):
                break
            out.append((FRAME_ID.unpack_from(payload, 8)[0], payload[12], payload[FRAME_HEADER.size:]))
        return out

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        """One look (BusABC.recv calls this until its timeout is spent): the ring moved to the
        queue, then a wait of at most RX_POLL_S for a frame, which a bus of this process wakes at once."""
        rx = self._rx
        if rx.empty():
            self._channel.drain()
        try:
            if timeout is not None and timeout <= 0:
                item = rx.get_nowait()
            else:
                item = rx.get(timeout=RX_POLL_S if timeout is None else min(timeout, RX_POLL_S))
        except queue.Empty:
            return None, False
        return decode_frame(item[0], self.channel, item[1]), False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._send_payload(len(msg.data or b""), encode_frame, msg)

    def send_data(self, arbitration_id: int, data: bytes, timeout: float | None = None) -> None:
        """send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False)), the
        same frame and errors, without building the message (a driver's frame every tick)."""
        self._send_payload(len(data), _standard_frame, arbitration_id, data)

    def _send_payload(self, n_data: int, build, *args) -> None:
        """The checks of a send, then build(*args)'s payload to the channel; any failure as one error."""
        if self._is_shutdown:
            raise can.CanOperationError(f"{self.channel_info}: bus is shut down")
        if n_data > 64:
            raise can.CanOperationError(f"{self.channel_info}: {n_data} data bytes, at most 64")
        try:
            self._shared.send(self._channel, self, build(*args))
        except Exception as exc:
            raise can.CanOperationError(f"{self.channel_info}: send failed: {exc}") from None

    def wait_for_remote(self, timeout_s: float) -> bool:
        """True once a bus in another process listens on this channel (frames sent before can be lost)."""
        return wait_for(lambda: self._shared.remote_matching(self.key), timeout_s, step=0.01)

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        super().shutdown()
        self._shared.detach(self.key, self)
        self._shared.release()

    @staticmethod
    def _detect_available_configs() -> list[dict]:
        return [{"interface": "zenoh", "channel": "can0"}]


def _as_list(value: Any) -> list[str]:
    if value is None:
        return []
    if isinstance(value, str):
        return [v.strip() for v in value.split(",") if v.strip()]
    return [str(v) for v in value]
