"""Xsens-style IMU framing (thesis 6.1.2, Fig. 6.2-6.3): bytes in, messages out, no I/O.

A message on the wire is

    PREAMBLE 0xFA | BID 0xFF | MID | LEN | [LEN_HI LEN_LO if LEN == 0xFF] | DATA (LEN bytes) | CHECKSUM

and it is valid when every byte after the preamble, the checksum included, sums to 0 mod 256.

`XsensFrameParser` is the finite-state machine of Fig. 6.3 (states PREAMBLE, BID, MID, LEN, the
two extended-length bytes, DATA, CHECKSUM). It keeps the bytes of the frame it is assembling, so
when a candidate fails (bad checksum, impossible length, a payload the decoder rejects) it rescans
from the byte after that candidate's preamble: a real frame swallowed by a false start (a 0xFA
inside garbage, a truncated frame) is still found. An optional `accept(mid, data)` check runs
before a candidate is consumed; the checksum alone lets 1 in 256 garbage candidates through, the
structural check of the decoder (MTData2 packets that tile the payload exactly, MTData of the
configured length) rejects nearly all of those.

`XsensDecoder` decodes MTData (0x32, the legacy layout fixed by the device's output settings)
and MTData2 (0x36, self-describing packets: data id 2 B, size 1 B, data; big-endian) into
`ImuSample` in SI units (rad, rad/s, m/s^2), and counts lost messages from the sample counter.
`encode_frame`, `encode_mtdata2`, `encode_mtdata` build messages for the tests and the simulator.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass, field
from typing import Callable, Iterable

PREAMBLE = 0xFA
BID_MASTER = 0xFF
LEN_EXTENDED = 0xFF
MAX_DATA_LEN = 2048  # the extended length of the protocol tops out here; a larger one is garbage

MID_MTDATA = 0x32
MID_MTDATA2 = 0x36
MID_NAMES = {MID_MTDATA: "MTData", MID_MTDATA2: "MTData2"}


# --- framing -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class XsensFrame:
    """One checksum-valid message: message id and payload."""

    mid: int
    data: bytes


class _State(enum.IntEnum):  # Fig. 6.3, with the extended-length branch spelled out
    PREAMBLE = 0
    BID = 1
    MID = 2
    LEN = 3
    LEN_HI = 4
    LEN_LO = 5
    DATA = 6
    CHECKSUM = 7


@dataclass
class FramingStats:
    frames: int = 0  # valid messages emitted
    corrupt: int = 0  # candidates that failed the checksum, the length bound or the payload check
    resyncs: int = 0  # valid messages reached only after skipping bytes (garbage, failed candidates)
    skipped_bytes: int = 0  # bytes that belonged to no valid message

    def as_dict(self) -> dict[str, int]:
        return {"frames": self.frames, "corrupt": self.corrupt, "resyncs": self.resyncs,
                "skipped_bytes": self.skipped_bytes}


class XsensFrameParser:
    """Streaming parser: feed() any chunks, get the complete valid frames found so far."""

    def __init__(self, accept: Callable[[int, bytes], bool] | None = None, bus_id: int = BID_MASTER) -> None:
        self._accept = accept
        self._bid = bus_id
        self._buf = bytearray()
        self._pos = 0  # next byte of _buf to examine
        self._start = 0  # index in _buf of the current candidate's preamble
        self._state = _State.PREAMBLE
        self._mid = 0
        self._len = 0
        self._unsynced = 0  # bytes skipped since the last valid frame
        self.stats = FramingStats()

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[XsensFrame]:
        buf = self._buf
        buf += chunk
        out: list[XsensFrame] = []
        pos, start, state = self._pos, self._start, self._state
        n = len(buf)
        while pos < n:
            if state == _State.PREAMBLE:
                j = buf.find(PREAMBLE, pos)
                if j < 0:
                    self._unsynced += n - pos
                    pos = n
                    break
                self._unsynced += j - pos
                start, pos, state = j, j + 1, _State.BID
            elif state == _State.BID:
                if buf[pos] != self._bid:  # not a frame start: this preamble was garbage
                    self._unsynced += 1
                    state = _State.PREAMBLE  # rescan from the byte after the preamble (= pos)
                    continue
                pos += 1
                state = _State.MID
            elif state == _State.MID:
                self._mid = buf[pos]
                pos += 1
                state = _State.LEN
            elif state == _State.LEN:
                length = buf[pos]
                pos += 1
                if length == LEN_EXTENDED:
                    state = _State.LEN_HI
                else:
                    self._len = length
                    state = _State.DATA
            elif state == _State.LEN_HI:
                self._len = buf[pos] << 8
                pos += 1
                state = _State.LEN_LO
            elif state == _State.LEN_LO:
                self._len |= buf[pos]
                pos += 1
                if self._len > MAX_DATA_LEN:
                    pos, state = self._reject(start)
                    continue
                state = _State.DATA
            elif state == _State.DATA:
                data_start = start + (6 if buf[start + 3] == LEN_EXTENDED else 4)
                if n - data_start < self._len:
                    pos = n  # wait for the rest of the payload
                    break
                pos = data_start + self._len
                state = _State.CHECKSUM
            else:  # CHECKSUM
                end = pos + 1
                if sum(buf[start + 1:end]) & 0xFF != 0:
                    pos, state = self._reject(start)
                    continue
                data_start = start + (6 if buf[start + 3] == LEN_EXTENDED else 4)
                data = bytes(buf[data_start:data_start + self._len])
                if self._accept is not None and not self._accept(self._mid, data):
                    pos, state = self._reject(start)
                    continue
                out.append(XsensFrame(self._mid, data))
                self.stats.frames += 1
                if self._unsynced:
                    self.stats.resyncs += 1
                    self.stats.skipped_bytes += self._unsynced
                    self._unsynced = 0
                pos, start, state = end, end, _State.PREAMBLE
        # drop consumed bytes; an unfinished candidate keeps its bytes for the rescan
        keep_from = pos if state == _State.PREAMBLE else start
        if keep_from:
            del buf[:keep_from]
            pos -= keep_from
        start = pos if state == _State.PREAMBLE else start - keep_from
        self._pos, self._start, self._state = pos, start, state
        return out

    def _reject(self, start: int) -> tuple[int, _State]:
        """A candidate failed: count it and rescan from the byte after its preamble."""
        self.stats.corrupt += 1
        self._unsynced += 1
        return start + 1, _State.PREAMBLE

    def finish(self) -> list[XsensFrame]:
        """End of stream: an unfinished candidate is a truncated (corrupt) message. Its bogus
        length may hide whole messages behind it, so rescan from the byte after its preamble
        until nothing is left pending; return the frames that rescan finds."""
        out: list[XsensFrame] = []
        while self._state != _State.PREAMBLE:
            self._pos, self._state = self._reject(self._start)
            out += self.feed(b"")
        self.stats.skipped_bytes += self._unsynced
        self._unsynced = 0
        self._buf.clear()
        self._pos = self._start = 0
        return out


def encode_frame(mid: int, data: bytes, bus_id: int = BID_MASTER) -> bytes:
    """One message with its length field (extended above 254 bytes) and checksum."""
    if len(data) > MAX_DATA_LEN:
        raise ValueError(f"Xsens payload of {len(data)} bytes exceeds {MAX_DATA_LEN}")
    if len(data) < LEN_EXTENDED:
        head = bytes([bus_id, mid, len(data)])
    else:
        head = bytes([bus_id, mid, LEN_EXTENDED, len(data) >> 8, len(data) & 0xFF])
    body = head + bytes(data)
    return bytes([PREAMBLE]) + body + bytes([(-sum(body)) & 0xFF])


# --- payloads ------------------------------------------------------------------------------------


@dataclass
class ImuSample:
    """One decoded IMU message in SI units; a quantity the message does not carry is None."""

    mid: int
    counter: int | None = None  # PacketCounter (MTData2) or sample counter (MTData), mod 65536
    sample_time_fine: int | None = None  # 10 kHz device clock ticks (MTData2 0x1060)
    quaternion: tuple[float, float, float, float] | None = None  # (w, x, y, z), sensor to world
    euler_rad: tuple[float, float, float] | None = None  # (roll, pitch, yaw), rad
    rate_of_turn: tuple[float, float, float] | None = None  # rad/s, sensor frame
    acceleration: tuple[float, float, float] | None = None  # m/s^2, sensor frame, gravity included
    free_acceleration: tuple[float, float, float] | None = None  # m/s^2, world frame, gravity removed
    magnetic_field: tuple[float, float, float] | None = None  # normalised to the calibration field (a.u.)
    temperature_degC: float | None = None
    status: int | None = None
    unsupported: list[int] = field(default_factory=list)  # data ids seen but not decoded

    def roll_pitch(self) -> tuple[float, float] | None:
        """(roll, pitch) in rad from the Euler angles or, failing those, the quaternion."""
        if self.euler_rad is not None:
            return self.euler_rad[0], self.euler_rad[1]
        if self.quaternion is not None:
            r, p, _ = quaternion_to_euler(self.quaternion)
            return r, p
        return None

    def as_dict(self) -> dict:
        """JSON-able, fields named by quantity with their unit."""
        out: dict = {"mid": self.mid, "kind": MID_NAMES.get(self.mid, f"0x{self.mid:02X}")}
        if self.counter is not None:
            out["counter"] = self.counter
        if self.sample_time_fine is not None:
            out["sample_time_fine"] = self.sample_time_fine
        if self.quaternion is not None:
            out["quaternion"] = list(self.quaternion)
        if self.euler_rad is not None:
            out["euler_rad"] = dict(zip(("roll", "pitch", "yaw"), self.euler_rad))
        for key, vec in (("rate_of_turn_rad_s", self.rate_of_turn),
                         ("acceleration_m_s2", self.acceleration),
                         ("free_acceleration_m_s2", self.free_acceleration),
                         ("magnetic_field_au", self.magnetic_field)):
            if vec is not None:
                out[key] = list(vec)
        if self.temperature_degC is not None:
            out["temperature_degC"] = self.temperature_degC
        if self.status is not None:
            out["status"] = self.status
        if self.unsupported:
            out["unsupported_data_ids"] = [f"0x{d:04X}" for d in self.unsupported]
        return out


def quaternion_to_euler(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """(w, x, y, z) -> (roll, pitch, yaw) in rad, the Z-Y-X convention Xsens uses for its Euler output."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


# MTData2 data ids: the high 12 bits name the quantity, the low 4 bits its format
# (bits 0-1 precision: 0 float32, 1 fp12.20, 2 fp16.32, 3 float64; bits 2-3 coordinate frame).
XDI_TEMPERATURE = 0x0810
XDI_PACKET_COUNTER = 0x1020
XDI_SAMPLE_TIME_FINE = 0x1060
XDI_QUATERNION = 0x2010
XDI_EULER = 0x2030
XDI_ACCELERATION = 0x4020
XDI_FREE_ACCELERATION = 0x4030
XDI_RATE_OF_TURN = 0x8020
XDI_MAGNETIC_FIELD = 0xC020
XDI_STATUS_WORD = 0xE020

_FLOAT_QUANTITIES = {  # quantity id -> (ImuSample field, element count)
    XDI_TEMPERATURE: ("temperature_degC", 1),
    XDI_QUATERNION: ("quaternion", 4),
    XDI_EULER: ("euler_rad", 3),
    XDI_ACCELERATION: ("acceleration", 3),
    XDI_FREE_ACCELERATION: ("free_acceleration", 3),
    XDI_RATE_OF_TURN: ("rate_of_turn", 3),
    XDI_MAGNETIC_FIELD: ("magnetic_field", 3),
}
_INT_QUANTITIES = {XDI_PACKET_COUNTER: ("counter", ">H"), XDI_SAMPLE_TIME_FINE: ("sample_time_fine", ">I"),
                   XDI_STATUS_WORD: ("status", ">I")}
PRECISION_FLOAT32, PRECISION_FP1220, PRECISION_FP1632, PRECISION_FLOAT64 = 0, 1, 2, 3
_PRECISION_SIZE = {PRECISION_FLOAT32: 4, PRECISION_FP1220: 4, PRECISION_FP1632: 6, PRECISION_FLOAT64: 8}
_DEG = math.pi / 180.0


def _decode_reals(raw: bytes, precision: int, count: int) -> tuple[float, ...] | None:
    if precision == PRECISION_FLOAT32:
        return struct.unpack(f">{count}f", raw)
    if precision == PRECISION_FLOAT64:
        return struct.unpack(f">{count}d", raw)
    if precision == PRECISION_FP1220:  # signed 32-bit fixed point with 20 fractional bits
        return tuple(v / (1 << 20) for v in struct.unpack(f">{count}i", raw))
    return None  # fp16.32: its byte order is not pinned down here, so it is reported, not guessed


def _mtdata2_packets(data: bytes) -> Iterable[tuple[int, bytes]] | None:
    """Split an MTData2 payload into (data id, bytes); None when the packets do not tile it exactly."""
    packets = []
    i, n = 0, len(data)
    while i < n:
        if n - i < 3:
            return None
        did = (data[i] << 8) | data[i + 1]
        size = data[i + 2]
        if n - i - 3 < size:
            return None
        packets.append((did, data[i + 3:i + 3 + size]))
        i += 3 + size
    return packets


def _expected_size(did: int) -> int | None:
    """Payload size a known data id must have; None for ids this decoder does not know."""
    quantity, precision = did & 0xFFF0, did & 0x3
    if quantity in _FLOAT_QUANTITIES:
        return _FLOAT_QUANTITIES[quantity][1] * _PRECISION_SIZE[precision]
    if did in _INT_QUANTITIES:
        return struct.calcsize(_INT_QUANTITIES[did][1])
    return None


class OrientationMode(str, enum.Enum):
    NONE = "none"
    QUATERNION = "quaternion"
    EULER = "euler"
    MATRIX = "matrix"


@dataclass(frozen=True)
class MTDataLayout:
    """The legacy MTData payload is not self-describing: its content follows the device's
    output mode and settings. Field order as the MT protocol defines it: temperature,
    calibrated data (acc, gyr, mag), orientation, sample counter; all float32 big-endian."""

    temperature: bool = False
    calibrated: bool = True
    orientation: OrientationMode = OrientationMode.EULER
    sample_counter: bool = True

    @property
    def size(self) -> int:
        n = 4 if self.temperature else 0
        n += 36 if self.calibrated else 0
        n += {OrientationMode.NONE: 0, OrientationMode.QUATERNION: 16, OrientationMode.EULER: 12,
              OrientationMode.MATRIX: 36}[self.orientation]
        return n + (2 if self.sample_counter else 0)


# What an MTi-class IMU can report: +-16 g, +-2000 deg/s (with margin), unit quaternions, Euler
# angles in their ranges. Anything else is a corrupt message that passed the checksum.
MAX_ACCELERATION = 200.0  # m/s^2
MAX_RATE_OF_TURN = 40.0  # rad/s
QUATERNION_NORM_TOL = 0.01


def plausible(s: "ImuSample") -> bool:
    def finite_within(vec, bound: float) -> bool:
        return vec is None or all(math.isfinite(v) and abs(v) <= bound for v in vec)

    if not (finite_within(s.acceleration, MAX_ACCELERATION) and finite_within(s.free_acceleration, MAX_ACCELERATION)
            and finite_within(s.rate_of_turn, MAX_RATE_OF_TURN) and finite_within(s.magnetic_field, 100.0)):
        return False
    if s.quaternion is not None:
        if not all(math.isfinite(v) for v in s.quaternion):
            return False
        if abs(math.sqrt(sum(v * v for v in s.quaternion)) - 1.0) > QUATERNION_NORM_TOL:
            return False
    if s.euler_rad is not None:
        roll, pitch, yaw = s.euler_rad
        if not (finite_within((roll, yaw), math.pi + 1e-6) and finite_within((pitch,), math.pi / 2 + 1e-6)):
            return False
    if s.temperature_degC is not None and not (math.isfinite(s.temperature_degC) and -60 <= s.temperature_degC <= 150):
        return False
    return True


class XsensDecoder:
    """Payload decoding and message accounting. `well_formed` is the parser's accept check."""

    def __init__(self, layout: MTDataLayout | None = None) -> None:
        self.layout = layout or MTDataLayout()
        self.messages = 0
        self.lost = 0  # messages missing by the sample counter
        self.other = 0  # valid frames of other message ids (acks, configuration replies)
        self.duplicates = 0  # messages repeating the previous counter
        self.counter_resets = 0
        self._last_counter: int | None = None

    def well_formed(self, mid: int, data: bytes) -> bool:
        """Structure and physics: the 8-bit checksum passes 1 in 256 corrupt candidates (a
        truncated message completed by the bytes of the next), so a message must also say
        something an IMU on a tractor can measure."""
        if mid == MID_MTDATA2:
            packets = _mtdata2_packets(data)
            if packets is None or not packets:
                return False
            for did, raw in packets:
                size = _expected_size(did)
                if size is not None and size != len(raw):
                    return False
            sample = self._decode_mtdata2(data)
            return sample is not None and plausible(sample)
        if mid == MID_MTDATA:
            if len(data) != self.layout.size:
                return False
            sample = self._decode_mtdata(data)
            return sample is not None and plausible(sample)
        return True

    def decode(self, frame: XsensFrame) -> ImuSample | None:
        """The sample of an MTData/MTData2 frame, None for other message ids."""
        if frame.mid == MID_MTDATA2:
            sample = self._decode_mtdata2(frame.data)
        elif frame.mid == MID_MTDATA:
            sample = self._decode_mtdata(frame.data)
        else:
            self.other += 1
            return None
        if sample is None:
            return None
        self.messages += 1
        if sample.counter is not None:
            if self._last_counter is not None:
                step = (sample.counter - self._last_counter) % 65536
                if step == 0:
                    self.duplicates += 1
                elif step > 32768:  # the counter went back: the device restarted, nothing was lost
                    self.counter_resets += 1
                else:
                    self.lost += step - 1
            self._last_counter = sample.counter
        return sample

    def _decode_mtdata2(self, data: bytes) -> ImuSample | None:
        packets = _mtdata2_packets(data)
        if packets is None:
            return None
        s = ImuSample(MID_MTDATA2)
        for did, raw in packets:
            quantity, precision = did & 0xFFF0, did & 0x3
            if quantity in _FLOAT_QUANTITIES and _expected_size(did) == len(raw):
                name, count = _FLOAT_QUANTITIES[quantity]
                values = _decode_reals(raw, precision, count)
                if values is None:
                    s.unsupported.append(did)
                    continue
                if quantity == XDI_EULER:  # Xsens sends degrees
                    values = tuple(v * _DEG for v in values)
                setattr(s, name, values[0] if count == 1 else tuple(values))
            elif did in _INT_QUANTITIES and _expected_size(did) == len(raw):
                name, fmt = _INT_QUANTITIES[did]
                setattr(s, name, struct.unpack(fmt, raw)[0])
            else:
                s.unsupported.append(did)
        return s

    def _decode_mtdata(self, data: bytes) -> ImuSample | None:
        lay = self.layout
        if len(data) != lay.size:
            return None
        s = ImuSample(MID_MTDATA)
        i = 0
        if lay.temperature:
            (s.temperature_degC,) = struct.unpack_from(">f", data, i)
            i += 4
        if lay.calibrated:
            v = struct.unpack_from(">9f", data, i)
            s.acceleration, s.rate_of_turn, s.magnetic_field = v[0:3], v[3:6], v[6:9]
            i += 36
        if lay.orientation == OrientationMode.QUATERNION:
            s.quaternion = struct.unpack_from(">4f", data, i)
            i += 16
        elif lay.orientation == OrientationMode.EULER:
            s.euler_rad = tuple(v * _DEG for v in struct.unpack_from(">3f", data, i))
            i += 12
        elif lay.orientation == OrientationMode.MATRIX:
            m = struct.unpack_from(">9f", data, i)  # column-major rotation matrix, sensor to world
            roll = math.atan2(m[5], m[8])
            pitch = -math.asin(max(-1.0, min(1.0, m[2])))
            yaw = math.atan2(m[1], m[0])
            s.euler_rad = (roll, pitch, yaw)
            i += 36
        if lay.sample_counter:
            (s.counter,) = struct.unpack_from(">H", data, i)
        return s


def encode_mtdata2(sample: ImuSample, precision: int = PRECISION_FLOAT32) -> bytes:
    """An MTData2 message carrying the sample's quantities (orientation in both forms if set)."""
    if precision not in (PRECISION_FLOAT32, PRECISION_FLOAT64):
        raise ValueError("the encoder writes float32 or float64 only")
    fmt = ">%d" + ("f" if precision == PRECISION_FLOAT32 else "d")
    payload = bytearray()

    def put(did: int, raw: bytes) -> None:
        payload.extend(struct.pack(">HB", did, len(raw)) + raw)

    if sample.counter is not None:
        put(XDI_PACKET_COUNTER, struct.pack(">H", sample.counter & 0xFFFF))
    if sample.sample_time_fine is not None:
        put(XDI_SAMPLE_TIME_FINE, struct.pack(">I", sample.sample_time_fine & 0xFFFFFFFF))
    if sample.temperature_degC is not None:
        put(XDI_TEMPERATURE | precision, struct.pack(fmt % 1, sample.temperature_degC))
    if sample.quaternion is not None:
        put(XDI_QUATERNION | precision, struct.pack(fmt % 4, *sample.quaternion))
    if sample.euler_rad is not None:
        put(XDI_EULER | precision, struct.pack(fmt % 3, *(v / _DEG for v in sample.euler_rad)))
    for did, vec in ((XDI_ACCELERATION, sample.acceleration), (XDI_FREE_ACCELERATION, sample.free_acceleration),
                     (XDI_RATE_OF_TURN, sample.rate_of_turn), (XDI_MAGNETIC_FIELD, sample.magnetic_field)):
        if vec is not None:
            put(did | precision, struct.pack(fmt % 3, *vec))
    if sample.status is not None:
        put(XDI_STATUS_WORD, struct.pack(">I", sample.status))
    return encode_frame(MID_MTDATA2, bytes(payload))


def encode_mtdata(sample: ImuSample, layout: MTDataLayout) -> bytes:
    """A legacy MTData message in the given layout; quantities the layout needs must be set."""
    payload = bytearray()
    if layout.temperature:
        payload += struct.pack(">f", sample.temperature_degC)
    if layout.calibrated:
        payload += struct.pack(">9f", *sample.acceleration, *sample.rate_of_turn,
                               *(sample.magnetic_field or (0.0, 0.0, 0.0)))
    if layout.orientation == OrientationMode.QUATERNION:
        payload += struct.pack(">4f", *sample.quaternion)
    elif layout.orientation == OrientationMode.EULER:
        payload += struct.pack(">3f", *(v / _DEG for v in sample.euler_rad))
    elif layout.orientation == OrientationMode.MATRIX:
        raise ValueError("the encoder does not write the rotation-matrix layout")
    if layout.sample_counter:
        payload += struct.pack(">H", sample.counter & 0xFFFF)
    return encode_frame(MID_MTDATA, bytes(payload))


class XsensStreamDecoder:
    """Parser + decoder: feed bytes, get ImuSamples; `summary()` holds every count."""

    def __init__(self, layout: MTDataLayout | None = None) -> None:
        self.decoder = XsensDecoder(layout)
        self.parser = XsensFrameParser(accept=self.decoder.well_formed)

    def feed(self, chunk: bytes) -> list[ImuSample]:
        out = []
        for frame in self.parser.feed(chunk):
            sample = self.decoder.decode(frame)
            if sample is not None:
                out.append(sample)
        return out

    def finish(self) -> list[ImuSample]:
        """End of stream: the samples hidden behind a truncated last candidate."""
        out = []
        for frame in self.parser.finish():
            sample = self.decoder.decode(frame)
            if sample is not None:
                out.append(sample)
        return out

    def summary(self) -> dict[str, int]:
        st = self.parser.stats
        return {"messages": self.decoder.messages, "corrupt": st.corrupt, "resyncs": st.resyncs,
                "lost": self.decoder.lost, "duplicates": self.decoder.duplicates,
                "counter_resets": self.decoder.counter_resets, "other_frames": self.decoder.other,
                "skipped_bytes": st.skipped_bytes}
