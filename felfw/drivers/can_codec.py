"""CAN frames of the loader (deploy/can/felfw.dbc, docs/can.md): pure encode/decode, no I/O.

The DBC is the one specification: its signal names are felfw's signal names (theta1, p1a, u1, ...),
its units say how to reach SI (deg -> rad, bar -> Pa, mm -> m), its `GenMsgCycleTime` and
`SigTimeoutMs` attributes give each frame's period and each signal's timeout. A frame with the
signals `alive_counter` (4 bit) and `checksum` (8 bit) is safety-relevant: the checksum is
CRC-8 SAE J1850 over the two low bytes of the frame id (little-endian) followed by the other data
bytes, so a frame that lands on the wrong id fails too; the counter steps by 1 (mod 16) per frame.

`CanReceiver.decode` checks a frame (unknown id, wrong length, failed checksum, frozen counter,
out-of-range value) and returns the faults it found instead of raising; only values that passed
become fresh. `CanReceiver.expire` turns values older than their timeout stale. `CanTransmitter`
encodes frames and keeps their counters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cantools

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
                         tuple(signals), checksum_byte, has_counter)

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


def frame_checksum(frame_id: int, data: bytes | bytearray, checksum_byte: int) -> int:
    return crc8_j1850(bytes((frame_id & 0xFF, (frame_id >> 8) & 0xFF)) + bytes(data[:checksum_byte])
                      + bytes(data[checksum_byte + 1:]))


@dataclass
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
        self._last_counter: dict[int, int] = {}
        self.counts = ReceiverCounts()

    def _fault(self, code: str, message: str) -> list[FrameFault]:
        self.counts.faults[code] += 1
        return [FrameFault(code, message)]

    def decode(self, frame_id: int, data: bytes | bytearray, t: float, is_extended: bool = False) -> list[FrameFault]:
        """Check one frame received at t (s); fresh values land in `signals`. Never raises."""
        spec = None if is_extended else self.frames.get(frame_id)
        if spec is None:
            if not is_extended and (frame_id in self.db.by_id or frame_id in self.ignore_ids):
                self.counts.ignored += 1
                return []
            kind = "extended" if is_extended else "standard"
            return self._fault(FAULT_UNKNOWN_ID, f"frame id 0x{frame_id:X} ({kind}) is not in {self.db.path.name}")
        if len(data) != spec.length:
            return self._fault(FAULT_LENGTH, f"{spec.name} (0x{frame_id:X}): {len(data)} bytes, expected {spec.length}")
        if spec.checksum_byte is not None:
            want = frame_checksum(frame_id, data, spec.checksum_byte)
            got = data[spec.checksum_byte]
            if got != want:
                return self._fault(FAULT_CHECKSUM, f"{spec.name} (0x{frame_id:X}): checksum 0x{got:02X}, expected 0x{want:02X}")
        try:
            raw = self.db.db.decode_message(frame_id, bytes(data), decode_choices=False)
        except Exception as exc:  # a DBC-valid length cannot fail, but never raise out of the driver
            return self._fault(FAULT_LENGTH, f"{spec.name} (0x{frame_id:X}): undecodable: {exc}")
        faults: list[FrameFault] = []
        if spec.has_counter:
            counter = int(raw[COUNTER_SIGNAL])
            last = self._last_counter.get(frame_id)
            if last is not None:
                step = (counter - last) % COUNTER_MODULO
                if step == 0:  # the sender repeats itself: its data is not new
                    return self._fault(FAULT_COUNTER, f"{spec.name} (0x{frame_id:X}): alive counter frozen at {counter}")
                self.counts.lost += step - 1
            self._last_counter[frame_id] = counter
        for sig in spec.signals:
            value = float(raw[sig.name]) * sig.to_si
            state = self.signals[sig.name]
            if not (sig.minimum_si <= value <= sig.maximum_si):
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


class CanTransmitter:
    """Encodes the frames a node sends, with their alive counters and checksums."""

    def __init__(self, db: CanDatabase, node: str | None = None) -> None:
        self.db = db
        self.frames = {f.name: f for f in (db.frames_from(node) if node else db.by_id.values())}
        self._counter: dict[int, int] = {}

    def encode(self, frame_name: str, values_si: dict[str, float], clamp: bool = False) -> tuple[int, bytes]:
        """(frame id, data). Values are SI; out of the DBC range they raise ValueError unless clamped
        (clamp=True models a sensor whose output saturates)."""
        spec = self.frames.get(frame_name)
        if spec is None:
            raise ConfigError(f"{self.db.path}: this node does not send frame {frame_name!r}")
        phys: dict[str, float] = {}
        for sig in spec.signals:
            if sig.name not in values_si:
                raise ValueError(f"{frame_name}: no value for {sig.name}")
            v = float(values_si[sig.name])
            if not math.isfinite(v):
                raise ValueError(f"{frame_name}: {sig.name} = {v}")
            if clamp:
                v = min(max(v, sig.minimum_si), sig.maximum_si)
            elif not (sig.minimum_si <= v <= sig.maximum_si):
                raise ValueError(f"{frame_name}: {sig.name} = {v:.6g} outside [{sig.minimum_si:.6g}, {sig.maximum_si:.6g}]")
            phys[sig.name] = v / sig.to_si
        if spec.has_counter:
            c = self._counter.get(spec.frame_id, -1)
            c = (c + 1) % COUNTER_MODULO
            self._counter[spec.frame_id] = c
            phys[COUNTER_SIGNAL] = c
        if spec.checksum_byte is not None:
            phys[CHECKSUM_SIGNAL] = 0
        data = bytearray(self.db.db.encode_message(spec.frame_id, phys, scaling=True, strict=not clamp))
        if spec.checksum_byte is not None:
            data[spec.checksum_byte] = frame_checksum(spec.frame_id, data, spec.checksum_byte)
        return spec.frame_id, bytes(data)
