"""CAN frames of the loader (deploy/can/felfw.dbc, docs/can.md): pure encode/decode, no I/O.

The DBC is the one specification: its signal names are felfw's signal names (theta1, p1a, u1, ...),
its units say how to reach SI (deg -> rad, bar -> Pa, mm -> m), its `GenMsgCycleTime` and
`SigTimeoutMs` attributes give each frame's period and each signal's timeout. A frame with the
signals `alive_counter` (4 bit) and `checksum` (8 bit) is safety-relevant: the checksum is
CRC-8 SAE J1850 over the two low bytes of the frame id (little-endian) followed by the other data
bytes, so a frame that lands on the wrong id fails too; the counter steps by 1 (mod 16) per frame.

`FrameLayout` is each frame's bit layout, compiled from the DBC once when the database loads:
the hot path decodes and encodes with integer shifts and masks, and cantools runs only at
configure time (tests/drivers/test_can_codec.py holds the layouts equal to cantools on every
frame of the DBC). Multiplexed and container frames are refused at load: the loader bus has none.

`CanReceiver.decode` checks a frame (unknown id, wrong length, failed checksum, frozen counter,
out-of-range value) and returns the faults it found instead of raising; only values that passed
become fresh. `CanReceiver.expire` turns values older than their timeout stale. `CanTransmitter`
encodes frames and keeps their counters; a frame of whole little-endian byte fields with linear
conversions (all but JoystickState) it packs with one struct format instead of the layout's shifts.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import cantools
from cantools.database.conversion import IdentityConversion, LinearIntegerConversion

from felfw.errors import ConfigError

DBC_NAME = "can/felfw.dbc"  # under deploy/ (or $FELFW_DEPLOY_DIR on a cab computer)
FELFW_NODE = "FELFW"
COUNTER_SIGNAL = "alive_counter"
CHECKSUM_SIGNAL = "checksum"
COUNTER_MODULO = 16
DEFAULT_TIMEOUT_CYCLES = 3.0  # a signal without SigTimeoutMs times out after this many frame periods

# DBC unit -> factor to SI. A unit not listed here is a config error, never silently 1.
UNIT_TO_SI = {"": 1.0, "deg": math.pi / 180.0, "bar": 1e5, "mm": 1e-3, "rpm": 1.0, "degC": 1.0}

FAULT_TIMEOUT = "can.timeout"
FAULT_CHECKSUM = "can.checksum"
FAULT_COUNTER = "can.counter"
FAULT_LENGTH = "can.length"
FAULT_UNKNOWN_ID = "can.unknown_id"
FAULT_RANGE = "can.range"
FAULT_CODES = (FAULT_TIMEOUT, FAULT_CHECKSUM, FAULT_COUNTER, FAULT_LENGTH, FAULT_UNKNOWN_ID, FAULT_RANGE)


def _crc8_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_J1850 = _crc8_table(0x1D)


def crc8_j1850(data: bytes | bytearray) -> int:
    """CRC-8 SAE J1850 (poly 0x1D, init 0xFF, final xor 0xFF); check value of b'123456789' is 0x4B."""
    crc = 0xFF
    for b in data:
        crc = _CRC8_J1850[crc ^ b]
    return crc ^ 0xFF


def _id_crc_state(frame_id: int) -> int:
    """The CRC after the two low id bytes (little-endian): a constant of the frame."""
    return _CRC8_J1850[_CRC8_J1850[0xFF ^ (frame_id & 0xFF)] ^ ((frame_id >> 8) & 0xFF)]


def frame_checksum(frame_id: int, data: bytes | bytearray, checksum_byte: int) -> int:
    """CRC-8 J1850 of the id's two low bytes and every data byte but the checksum's (docs/can.md)."""
    return _checksum_after_id(_id_crc_state(frame_id), data, checksum_byte)


def _checksum_after_id(crc: int, data: bytes | bytearray, checksum_byte: int) -> int:
    """frame_checksum from the id's CRC state (a constant of the frame, kept by the transmitter)."""
    table = _CRC8_J1850
    for b in data[:checksum_byte]:
        crc = table[crc ^ b]
    for b in data[checksum_byte + 1:]:
        crc = table[crc ^ b]
    return crc ^ 0xFF


def _with_checksum(data: bytes, checksum_byte: int, id_crc: int) -> bytes:
    """data with its checksum byte computed over the rest of the frame (the id's CRC state given)."""
    return data[:checksum_byte] + bytes((_checksum_after_id(id_crc, data, checksum_byte),)) + data[checksum_byte + 1:]


# struct formats of IEEE float raw values (SIG_VALTYPE_ 1 and 2), read from the raw bits big-endian
_FLOAT_FORMATS = {32: ">f", 64: ">d"}


@dataclass(frozen=True)
class FieldLayout:
    """Where one signal's raw value sits and how it scales, as cantools defines it.

    raw = (frame >> shift) & mask, with the frame's bytes read as one little-endian integer for
    an Intel signal and as one big-endian integer for a Motorola one (cantools numbers a
    Motorola signal's start bit as its most significant bit, in the DBC's sawtooth order)."""

    name: str
    big_endian: bool
    shift: int
    length: int
    signed: bool
    float_format: str | None
    scale: float | int
    offset: float | int
    identity: bool  # cantools returns the raw value as it is (scale 1, offset 0)
    integer_scaling: bool  # cantools' LinearIntegerConversion: integer scale and offset

    @property
    def raw_range(self) -> tuple[int, int]:
        """The lowest and highest raw integer the field holds (two's complement where signed)."""
        if self.signed:
            return -(1 << (self.length - 1)), (1 << (self.length - 1)) - 1
        return 0, (1 << self.length) - 1


class FrameLayout:
    """The bit layout of one frame, compiled once from its cantools message: `decode` and
    `encode` give the same values and bytes as cantools' decode_message(decode_choices=False)
    and encode_message(scaling=True, strict=False, padding=False), with shifts and masks only."""

    def __init__(self, msg, where: str) -> None:
        if msg.is_container or msg.is_multiplexed():
            raise ConfigError(f"{where}: multiplexed and container frames are not used on the loader bus")
        self.length = msg.length
        bits = 8 * msg.length
        fields = []
        for sig in msg.signals:
            conv = sig.conversion
            if conv.is_float and sig.length not in _FLOAT_FORMATS:
                raise ConfigError(f"{where}: signal {sig.name}: a float signal must be 32 or 64 bits")
            big = sig.byte_order == "big_endian"
            # cantools' start_bit(): the Motorola MSB's position counted from the frame's first bit
            shift = bits - (8 * (sig.start // 8) + 7 - sig.start % 8) - sig.length if big else sig.start
            if shift < 0 or shift + sig.length > bits:
                raise ConfigError(f"{where}: signal {sig.name} does not fit in {msg.length} bytes")
            numeric = getattr(conv, "_conversion", conv)  # a NamedSignalConversion scales through its inner one
            fields.append(FieldLayout(
                sig.name, big, shift, sig.length, bool(sig.is_signed) and not conv.is_float,
                _FLOAT_FORMATS[sig.length] if conv.is_float else None, numeric.scale, numeric.offset,
                isinstance(numeric, IdentityConversion), isinstance(numeric, LinearIntegerConversion)))
        self.fields = tuple(fields)
        self.names = tuple(f.name for f in fields)
        self._any_big = any(f.big_endian for f in fields)
        self._any_little = not all(f.big_endian for f in fields)
        # the per-field constants of the hot loops, as plain tuples
        self._decode = tuple((f.big_endian, f.shift, (1 << f.length) - 1, (1 << (f.length - 1)) if f.signed else 0,
                              f.float_format, f.length // 8, f.scale, f.offset, f.identity) for f in fields)
        # the conversion as a code (_to_raw's branches: 0 identity, 1 integer scaling, 2 linear)
        self._encode = tuple((f.name, f.length, f.big_endian, f.shift, (1 << f.length) - 1, *f.raw_range,
                              0 if f.identity else (1 if f.integer_scaling else 2), f.scale, f.offset, f.float_format)
                             for f in fields)

    def decode(self, data: bytes | bytearray) -> list[float | int]:
        """Physical values in the DBC's units, in the order of `names`; data has `length` bytes."""
        return self.decode_fields(data, self._decode)

    def fields_decoder(self, names: Sequence[str]) -> tuple:
        """What decode_fields needs to decode only these fields, in this order (compiled once)."""
        return tuple(self._decode[self.names.index(n)] for n in names)

    def decode_fields(self, data: bytes | bytearray, fields: tuple) -> list[float | int]:
        """decode's values of the fields `fields_decoder` compiled, in its order."""
        little = int.from_bytes(data, "little") if self._any_little else 0
        big = int.from_bytes(data, "big") if self._any_big else 0
        out = []
        for big_endian, shift, mask, sign, float_format, nbytes, scale, offset, identity in fields:
            raw = ((big if big_endian else little) >> shift) & mask
            if float_format is not None:
                raw = struct.unpack(float_format, raw.to_bytes(nbytes, "big"))[0]
            elif raw & sign:
                raw -= mask + 1  # two's complement
            out.append(raw if identity else raw * scale + offset)
        return out

    def encode(self, values: Sequence[float | int]) -> bytes:
        """The frame's bytes from physical values in the order of `names` (unused bits 0).
        A value whose raw number does not fit its bits raises ValueError."""
        little = big = 0
        for (name, length, big_endian, shift, mask, lo, hi, conversion, scale, offset, float_format), value \
                in zip(self._encode, values):
            # cantools' numeric_scaled_to_raw, conversion by conversion (round half to even)
            if conversion == 0:
                raw = value
            elif conversion == 1:
                raw = value - offset
                quotient, remainder = divmod(raw, scale)
                raw = quotient if remainder == 0 else raw / scale  # exact where the scale divides
            else:
                raw = (value - offset) / scale
            if float_format is not None:
                raw = int.from_bytes(struct.pack(float_format, raw), "big")
            else:
                raw = round(raw)
                if lo <= raw <= hi:
                    raw &= mask  # two's complement
                else:
                    raise ValueError(f"{name} = {value!r}: raw {raw} does not fit {length} bits")
            if big_endian:
                big |= raw << shift
            else:
                little |= raw << shift
        if not self._any_big:
            return little.to_bytes(self.length, "little")
        return (big | int.from_bytes(little.to_bytes(self.length, "little"), "big")).to_bytes(self.length, "big")


def _byte_format(layout: FrameLayout, names: Sequence[str]) -> str | None:
    """The struct format that packs these fields' raw values, in this order, into the frame, or
    None: each field little-endian, starting on a byte, alone in its bytes, no float; a field
    narrower than its bytes unsigned (its value fits, the other bits stay 0)."""
    codes = {1: "b", 2: "h", 4: "i", 8: "q"}
    spans, by_name = [], {f.name: f for f in layout.fields}
    for order, name in enumerate(names):
        f = by_name[name]
        width = (f.length + 7) // 8
        if f.big_endian or f.float_format is not None or f.shift % 8 or width not in codes \
                or (f.signed and f.length != 8 * width):
            return None
        spans.append((f.shift // 8, width, order, codes[width] if f.signed else codes[width].upper()))
    spans.sort()
    fmt, at = "<", 0
    for start, width, _, code in spans:
        if start < at:
            return None  # two fields share a byte
        fmt += "x" * (start - at) + code
        at = start + width
    if at > layout.length:
        return None
    fmt += "x" * (layout.length - at)
    # struct packs in byte order; the values come in `names` order
    if [o for _, _, o, _ in spans] != list(range(len(names))):
        return None
    return fmt


@dataclass(frozen=True)
class SignalSpec:
    name: str  # the felfw signal name
    to_si: float  # DBC physical unit -> SI
    minimum_si: float
    maximum_si: float
    timeout_s: float


@dataclass(frozen=True)
class FrameSpec:
    name: str
    frame_id: int
    length: int
    cycle_s: float | None
    senders: tuple[str, ...]
    receivers: frozenset[str]
    signals: tuple[SignalSpec, ...]
    checksum_byte: int | None  # index of the checksum byte, None if the frame has none
    has_counter: bool
    layout: FrameLayout = field(compare=False, repr=False)

    @property
    def protected(self) -> bool:
        return self.checksum_byte is not None and self.has_counter


@dataclass(frozen=True)
class FrameFault:
    code: str
    message: str


class CanDatabase:
    """The DBC, checked once at load, as FrameSpecs by id and by name."""

    def __init__(self, path: str | Path | None = None, timeout_cycles: float = DEFAULT_TIMEOUT_CYCLES) -> None:
        if path is None:
            from felfw.config.loader import deploy_dir

            path = deploy_dir() / DBC_NAME
        self.path = Path(path)
        try:
            self.db = cantools.database.load_file(str(self.path), strict=True)
        except FileNotFoundError:
            raise ConfigError(f"{self.path}: CAN database not found") from None
        except Exception as exc:  # cantools raises several parser exception types
            raise ConfigError(f"{self.path}: not a valid DBC: {str(exc).splitlines()[0]}") from None
        self.by_id: dict[int, FrameSpec] = {}
        self.by_name: dict[str, FrameSpec] = {}
        for msg in self.db.messages:
            spec = self._frame_spec(msg, timeout_cycles)
            self.by_id[spec.frame_id] = spec
            self.by_name[spec.name] = spec

    def _frame_spec(self, msg, timeout_cycles: float) -> FrameSpec:
        where = f"{self.path}: frame {msg.name}"
        if msg.is_extended_frame:
            raise ConfigError(f"{where}: extended ids are not used on the loader bus")
        cycle_s = msg.cycle_time / 1000.0 if msg.cycle_time else None
        signals, checksum_byte, has_counter = [], None, False
        receivers: set[str] = set()
        for sig in msg.signals:
            receivers.update(sig.receivers)
            if sig.name == CHECKSUM_SIGNAL:
                if sig.length != 8 or sig.start % 8 or sig.byte_order != "little_endian":
                    raise ConfigError(f"{where}: checksum must be one whole byte")
                checksum_byte = sig.start // 8
                continue
            if sig.name == COUNTER_SIGNAL:
                if sig.length != 4:
                    raise ConfigError(f"{where}: alive_counter must be 4 bits")
                has_counter = True
                continue
            unit = sig.unit or ""
            if unit not in UNIT_TO_SI:
                raise ConfigError(f"{where}: signal {sig.name} unit {unit!r}: expected one of {sorted(UNIT_TO_SI)}")
            if sig.minimum is None or sig.maximum is None:
                raise ConfigError(f"{where}: signal {sig.name} needs a [min|max] range")
            attrs = sig.dbc.attributes if sig.dbc is not None else {}
            if "SigTimeoutMs" in attrs and attrs["SigTimeoutMs"].value:
                timeout_s = attrs["SigTimeoutMs"].value / 1000.0
            elif cycle_s is not None:
                timeout_s = timeout_cycles * cycle_s
            else:
                raise ConfigError(f"{where}: signal {sig.name} has neither SigTimeoutMs nor a GenMsgCycleTime")
            k = UNIT_TO_SI[unit]
            signals.append(SignalSpec(sig.name, k, sig.minimum * k, sig.maximum * k, timeout_s))
        if (checksum_byte is None) != (not has_counter):
            raise ConfigError(f"{where}: a safety-relevant frame needs both alive_counter and checksum")
        return FrameSpec(msg.name, msg.frame_id, msg.length, cycle_s, tuple(msg.senders), frozenset(receivers),
                         tuple(signals), checksum_byte, has_counter, FrameLayout(msg, where))

    def frame(self, name: str) -> FrameSpec:
        try:
            return self.by_name[name]
        except KeyError:
            raise ConfigError(f"{self.path}: no frame {name!r} (frames: {', '.join(sorted(self.by_name))})") from None

    def frames_for(self, node: str) -> list[FrameSpec]:
        return [f for f in self.by_id.values() if node in f.receivers]

    def frames_from(self, node: str) -> list[FrameSpec]:
        return [f for f in self.by_id.values() if node in f.senders]

    def signal_names(self, frames: list[FrameSpec]) -> list[str]:
        return [s.name for f in frames for s in f.signals]


@dataclass(slots=True)
class SignalState:
    spec: SignalSpec
    value: float = math.nan  # SI
    stamp: float = math.nan  # time of the last good value, s
    fresh: bool = False
    timed_out: bool = False
    since: float = 0.0  # when the receiver started or last had a good value: the timeout runs from here


@dataclass
class ReceiverCounts:
    frames: int = 0  # frames that passed every check
    lost: int = 0  # frames missing by the alive counter
    ignored: int = 0  # frames of the DBC addressed to other nodes
    faults: dict[str, int] = field(default_factory=lambda: {code: 0 for code in FAULT_CODES})

    def as_dict(self) -> dict:
        return {"frames": self.frames, "lost": self.lost, "ignored": self.ignored, "faults": dict(self.faults)}


class CanReceiver:
    """Checks and decodes the frames a node receives; keeps each signal's value and freshness."""

    def __init__(self, db: CanDatabase, node: str = FELFW_NODE, start_s: float = 0.0,
                 ignore_ids: tuple[int, ...] = (), watch: tuple[str, ...] | None = None) -> None:
        self.db = db
        self.node = node
        self.frames = {f.frame_id: f for f in db.frames_for(node)}
        self.ignore_ids = frozenset(ignore_ids)
        self.signals = {s.name: SignalState(s, since=start_s) for f in self.frames.values() for s in f.signals}
        # the signals whose timeouts count: a sensor that is not fitted (x1, rpm) is not missing
        self.watched = [self.signals[n] for n in (watch if watch is not None else self.signals)]
        # per frame, what decode looks up for every frame (~600 a second): its length, checksum
        # byte and the id's CRC state, its layout's decoder of the signals and the counter (last, if
        # any; not the checksum: it is checked over the bytes), and per signal its state, where
        # it sits among the decoded values, its scale to SI and its range
        self._decoders = {fid: (f, f.length, f.checksum_byte,
                                _id_crc_state(fid) if f.checksum_byte is not None else None, f.layout.decode_fields,
                                f.layout.fields_decoder([s.name for s in f.signals]
                                                        + ([COUNTER_SIGNAL] if f.has_counter else [])),
                                f.has_counter,
                                tuple((s, self.signals[s.name], at, s.to_si, s.minimum_si, s.maximum_si)
                                      for at, s in enumerate(f.signals)))
                          for fid, f in self.frames.items()}
        self._last_counter: dict[int, int] = {}
        self.counts = ReceiverCounts()

    def _fault(self, code: str, message: str) -> list[FrameFault]:
        self.counts.faults[code] += 1
        return [FrameFault(code, message)]

    def decode(self, frame_id: int, data: bytes | bytearray, t: float, is_extended: bool = False) -> list[FrameFault]:
        """Check one frame received at t (s); fresh values land in `signals`. Never raises."""
        decoder = None if is_extended else self._decoders.get(frame_id)
        if decoder is None:
            if not is_extended and (frame_id in self.db.by_id or frame_id in self.ignore_ids):
                self.counts.ignored += 1
                return []
            kind = "extended" if is_extended else "standard"
            return self._fault(FAULT_UNKNOWN_ID, f"frame id 0x{frame_id:X} ({kind}) is not in {self.db.path.name}")
        spec, length, checksum_byte, id_crc, decode_fields, fields, has_counter, signals = decoder
        if len(data) != length:
            return self._fault(FAULT_LENGTH, f"{spec.name} (0x{frame_id:X}): {len(data)} bytes, expected {length}")
        if checksum_byte is not None:
            want = _checksum_after_id(id_crc, data, checksum_byte)  # frame_checksum, the id's part kept
            got = data[checksum_byte]
            if got != want:
                return self._fault(FAULT_CHECKSUM, f"{spec.name} (0x{frame_id:X}): checksum 0x{got:02X}, expected 0x{want:02X}")
        raw = decode_fields(data, fields)  # the length is checked: shifts and masks cannot fail
        faults: list[FrameFault] = []
        if has_counter:
            counter = int(raw[-1])
            last = self._last_counter.get(frame_id)
            if last is not None:
                step = (counter - last) % COUNTER_MODULO
                if step == 0:  # the sender repeats itself: its data is not new
                    return self._fault(FAULT_COUNTER, f"{spec.name} (0x{frame_id:X}): alive counter frozen at {counter}")
                self.counts.lost += step - 1
            self._last_counter[frame_id] = counter
        for sig, state, at, to_si, lo, hi in signals:
            value = float(raw[at]) * to_si
            if not (lo <= value <= hi):
                state.fresh = False  # a sensor reading outside its range is broken: not usable now
                faults += self._fault(FAULT_RANGE, f"{sig.name} = {value:.6g} SI outside "
                                                   f"[{sig.minimum_si:.6g}, {sig.maximum_si:.6g}] in {spec.name}")
                continue
            state.value, state.stamp, state.fresh, state.timed_out, state.since = value, t, True, False, t
        if not faults:
            self.counts.frames += 1
        return faults

    def expire(self, t: float) -> list[FrameFault]:
        """Mark values older than their timeout stale; a fault for each signal that just timed out."""
        faults = []
        for st in self.watched:
            if t - st.since > st.spec.timeout_s + 1e-9:
                st.fresh = False
                if not st.timed_out:
                    st.timed_out = True
                    age = t - st.since
                    faults += self._fault(FAULT_TIMEOUT, f"{st.spec.name}: no valid value for {age:.3f} s "
                                                         f"(timeout {st.spec.timeout_s:.3f} s)")
        return faults

    def timed_out(self) -> list[str]:
        return [st.spec.name for st in self.watched if st.timed_out]


def _struct_plan(spec: FrameSpec) -> tuple[Callable[..., bytes], tuple] | None:
    """encode's struct path for one frame: the struct format's pack and, per signal, the layout's
    (offset, scale), or None where FrameLayout.encode's shifts serve. It needs whole little-endian
    bytes (_byte_format) and linear conversions (FrameLayout.encode's third branch), and the raws
    of the range's ends inside the field's bits: the raw is monotonic in the value, so no value
    encode lets through can then overflow, and the layout's "does not fit" check has nothing to catch."""
    layout, signals = spec.layout, spec.signals
    by_name = {f.name: f for f in layout.fields}
    fields = [by_name[s.name] for s in signals]
    if any(f.identity or f.integer_scaling or f.float_format is not None for f in fields):
        return None
    names = [s.name for s in signals] + ([COUNTER_SIGNAL, CHECKSUM_SIGNAL] if spec.protected else [])
    fmt = _byte_format(layout, names)
    if fmt is None:
        return None
    for s, f in zip(signals, fields):
        raw_lo, raw_hi = f.raw_range
        if not all(raw_lo <= round((v / s.to_si - f.offset) / f.scale) <= raw_hi for v in (s.minimum_si, s.maximum_si)):
            return None
    return struct.Struct(fmt).pack, tuple((f.offset, f.scale) for f in fields)


class CanTransmitter:
    """Encodes the frames a node sends, with their alive counters and checksums."""

    def __init__(self, db: CanDatabase, node: str | None = None) -> None:
        self.db = db
        self.frames = {f.name: f for f in (db.frames_from(node) if node else db.by_id.values())}
        self._counter: dict[int, int] = {}
        # per frame, what encode looks up: the signals' (name, range, unit), which of (its signals...,
        # the counter, the checksum) each layout field takes (None: in that order), the checksum's id
        # state, and the struct path's pack where the layout allows it (_struct_plan), with each
        # signal's layout offset and scale (None: the layout's shifts encode the physical values)
        self._plans = {}
        for f in self.frames.values():
            names = [s.name for s in f.signals] + [COUNTER_SIGNAL, CHECKSUM_SIGNAL]
            order = tuple(names.index(n) for n in f.layout.names)
            packed = _struct_plan(f)
            pack, scaling = packed if packed is not None else (None, [(None, None)] * len(f.signals))
            self._plans[f.name] = (f, tuple((s.name, s.minimum_si, s.maximum_si, s.to_si, *at)
                                            for s, at in zip(f.signals, scaling)),
                                   None if order == tuple(range(len(names))) else order, f.layout.encode,
                                   _id_crc_state(f.frame_id) if f.checksum_byte is not None else None, pack)

    def packs_with_struct(self, frame_name: str) -> bool:
        """Whether encode packs this frame with one struct format (else the layout's shifts): the
        same bytes either way (tests/drivers/test_can_codec.py), the struct path in fewer steps
        (a driver's frame every tick)."""
        return self._plans[frame_name][5] is not None

    def encode(self, frame_name: str, values_si: dict[str, float], clamp: bool = False) -> tuple[int, bytes]:
        """(frame id, data). Values are SI; out of the DBC range they raise ValueError unless clamped
        (clamp=True models a sensor whose output saturates)."""
        plan = self._plans.get(frame_name)
        if plan is None:
            raise ConfigError(f"{self.db.path}: this node does not send frame {frame_name!r}")
        spec, signals, order, layout_encode, id_crc, pack = plan
        phys: list[float | int] = []  # the physical values, or with the struct path their raws
        for name, lo, hi, to_si, offset, scale in signals:
            if name not in values_si:
                raise ValueError(f"{frame_name}: no value for {name}")
            v = float(values_si[name])
            if not math.isfinite(v):
                raise ValueError(f"{frame_name}: {name} = {v}")
            if clamp:
                v = min(max(v, lo), hi)
            elif not (lo <= v <= hi):
                raise ValueError(f"{frame_name}: {name} = {v:.6g} outside [{lo:.6g}, {hi:.6g}]")
            # the struct path: FrameLayout.encode's linear conversion (round half to even)
            phys.append(v / to_si if scale is None else round((v / to_si - offset) / scale))
        c = 0
        if spec.has_counter:
            c = (self._counter.get(spec.frame_id, -1) + 1) % COUNTER_MODULO
            self._counter[spec.frame_id] = c
        if pack is not None:
            if id_crc is None:
                return spec.frame_id, pack(*phys)
            return spec.frame_id, _with_checksum(pack(*phys, c, 0), spec.checksum_byte, id_crc)
        phys += (c, 0)  # the counter, and the checksum as 0 until it is computed over the frame
        data = layout_encode(phys if order is None else [phys[i] for i in order])  # None: the layout's order
        if id_crc is None:
            return spec.frame_id, data
        return spec.frame_id, _with_checksum(data, spec.checksum_byte, id_crc)
