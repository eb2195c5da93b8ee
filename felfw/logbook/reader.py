"""Reading felfw MCAP logs, complete or cut short.

A logger that was killed (SIGKILL, power cut) leaves a file without summary and footer, and
often with half a chunk at its end. The ``mcap`` readers need the footer to seek and stop
with an error at the torn record, so this reader first walks the record framing (opcode,
length) to find where the last *complete* record ends, then lets the library's
:class:`~mcap.stream_reader.StreamReader` parse exactly that prefix. Chunks are CRC-checked;
a corrupt one is counted and skipped, the rest is read. The result says whether each file
was complete and how many bytes at its end could not be used.
"""

from __future__ import annotations

import io
import json
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader, breakup_chunk

from felfw.errors import DataError
from felfw.logbook.schemas import CDR_LE_HEADER, LOGGER_STATUS_TOPIC, RUN_METADATA_NAME, SIGNAL_MESSAGE_SIZE, SIGNAL_SCHEMA_NAME

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
_RECORD_HEAD = struct.Struct("<BQ")
_VALID_OPCODES = {int(op) for op in Opcode}

SIGNAL_DTYPE = np.dtype([("cdr", "V4"), ("stamp", "<f8"), ("value", "<f8"), ("seq", "<u8"), ("valid", "u1")])
assert SIGNAL_DTYPE.itemsize == SIGNAL_MESSAGE_SIZE


@dataclass
class SignalTrace:
    """All samples of one signal in a log, in the order they were recorded."""

    name: str
    plane: str
    unit: str
    topic: str
    stamp: np.ndarray  # s
    value: np.ndarray  # SI unit ``unit``
    seq: np.ndarray  # uint64
    valid: np.ndarray  # bool
    log_ns: np.ndarray  # int64, receive (bus) or tick (plugin) time


@dataclass
class FileReport:
    path: str
    size: int
    complete: bool  # footer and closing magic present
    unread_bytes: int  # torn tail that could not be used
    chunks: int
    corrupt_chunks: int
    compression: list[str]
    metadata: dict[str, str]
    largest_chunk_bytes: int = 0  # on disk, with its message indexes


@dataclass
class LogData:
    paths: list[str]
    signals: dict[str, SignalTrace]
    events: dict[str, list[tuple[int, Any]]]  # JSON channels: topic -> [(log_ns, object)]
    channels: dict[str, dict[str, Any]]  # topic -> schema name/encoding, message encoding, metadata
    files: list[FileReport]
    malformed: int = 0

    @property
    def complete(self) -> bool:
        return all(f.complete for f in self.files)

    def signal(self, name: str) -> SignalTrace:
        try:
            return self.signals[name]
        except KeyError:
            have = ", ".join(sorted(self.signals)) or "none"
            raise DataError(f"{', '.join(self.paths)}: no signal {name!r} in the log (has: {have})") from None

    def meta_docs(self) -> Iterator[dict[str, Any]]:
        """The last catalogue document of each meta topic, in topic order."""
        for topic, items in self.events.items():
            if topic.endswith("/meta") and items:
                yield items[-1][1]

    def catalogue(self) -> dict[str, dict[str, Any]]:
        """The last signal catalogue the log holds (name -> entry), or {}."""
        doc = next(self.meta_docs(), None)
        if doc is None:
            return {}
        return {e["name"]: e for e in doc.get("signals", []) if isinstance(e, dict) and "name" in e}

    def faults(self) -> list[dict[str, Any]]:
        """Every fault message, with its log time (s) as ``t_log``, in time order."""
        out = []
        for topic, items in self.events.items():
            parts = topic.split("/")
            if len(parts) == 4 and parts[2] == "fault":
                for log_ns, doc in items:
                    out.append({**doc, "t_log": log_ns * 1e-9, "plugin": doc.get("plugin", parts[3])})
        return sorted(out, key=lambda d: d["t_log"])

    def logger_status(self) -> dict[str, Any] | None:
        items = self.events.get(LOGGER_STATUS_TOPIC)
        return items[-1][1] if items else None


# ---------------------------------------------------------------------------------------------


def complete_prefix(f: io.BufferedReader, size: int) -> tuple[int, bool, int]:
    """Walk the record framing of an MCAP file (magic at offset 0). Returns the end offset of
    the last complete record (including the closing magic when there is one), whether the file
    ends with footer + magic, and the most bytes one chunk took on disk with its message indexes
    (what one chunk closing adds to the file: the most a cut can take from the data)."""
    pos = len(MAGIC)
    largest = span = 0
    while pos + _RECORD_HEAD.size <= size:
        f.seek(pos)
        opcode, length = _RECORD_HEAD.unpack(f.read(_RECORD_HEAD.size))
        if opcode not in _VALID_OPCODES and opcode < 0x80:
            break  # zeros or garbage past the last real write
        end = pos + _RECORD_HEAD.size + length
        if end > size:
            break  # torn record
        if opcode == Opcode.CHUNK:
            span = end - pos
        elif opcode == Opcode.MESSAGE_INDEX:
            span += end - pos
        largest = max(largest, span)
        pos = end
        if opcode == Opcode.FOOTER:
            f.seek(pos)
            if f.read(len(MAGIC)) == MAGIC:
                return pos + len(MAGIC), True, largest
            return pos, False, largest
    return pos, False, largest


class _Prefix(io.RawIOBase):
    """The first ``end`` bytes of a file, as a stream (so the parser stops at a record edge)."""

    def __init__(self, f: io.BufferedReader, end: int) -> None:
        self._f, self._end = f, end

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        left = self._end - self._f.tell()
        if left <= 0:
            return 0
        n = self._f.readinto(memoryview(b)[: min(len(b), left)])
        return n or 0


class _Accumulator:
    def __init__(self) -> None:
        self.signal_parts: dict[str, list[bytes]] = {}
        self.signal_log: dict[str, list[int]] = {}
        self.events: dict[str, list[tuple[int, Any]]] = {}
        self.channels: dict[str, dict[str, Any]] = {}
        self.malformed = 0


def iter_records(path: str | os.PathLike) -> Iterator[Any]:
    """Every usable record of an MCAP file in order, chunks opened (CRC-checked; a corrupt one
    is skipped), stopping at the last complete record. Returns (as the generator's value) a
    :class:`FileReport`; the report's ``metadata`` is the file's ``felfw.log`` record."""
    path = Path(path)
    try:
        size = path.stat().st_size
        fh = open(path, "rb")
    except FileNotFoundError:
        raise DataError(f"{path}: no such log file") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot read: {exc.strerror or exc}") from None
    with fh:
        if fh.read(len(MAGIC)) != MAGIC:
            raise DataError(f"{path}: not an MCAP file (no MCAP magic at its start)")
        end, complete, largest = complete_prefix(fh, size)
        fh.seek(0)
        reader = StreamReader(io.BufferedReader(_Prefix(fh, end)), skip_magic=False, emit_chunks=True)
        report = FileReport(str(path), size, complete, 0 if complete else size - end, 0, 0, [], {}, largest)
        compression: set[str] = set()
        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    report.chunks += 1
                    compression.add(record.compression or "none")
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except (McapError, ValueError, EOFError, struct.error, RuntimeError):
                        report.corrupt_chunks += 1
                        continue
                    yield from inner
                else:
                    if isinstance(record, Metadata) and record.name == RUN_METADATA_NAME:
                        report.metadata = dict(record.metadata)
                    yield record
        except EndOfFile:
            pass  # the prefix ends without a footer: a cut-short file, read as far as it goes
        report.compression = sorted(compression)
    return report


def _read_file(path: Path, acc: _Accumulator) -> FileReport:
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    records = iter_records(path)
    while True:
        try:
            record = next(records)
        except StopIteration as done:
            return done.value
        if not isinstance(record, (Metadata, Statistics)):
            _take(record, schemas, channels, acc)


def _take(record: Any, schemas: dict[int, Schema], channels: dict[int, Channel], acc: _Accumulator) -> None:
    if isinstance(record, Message):
        ch = channels.get(record.channel_id)
        if ch is None:
            acc.malformed += 1
            return
        topic = ch.topic
        sch = schemas.get(ch.schema_id)
        if sch is not None and sch.name == SIGNAL_SCHEMA_NAME:
            data = record.data
            if len(data) != SIGNAL_MESSAGE_SIZE or data[:4] != CDR_LE_HEADER:
                acc.malformed += 1
                return
            acc.signal_parts[topic].append(data)
            acc.signal_log[topic].append(record.log_time)
        else:
            try:
                doc = json.loads(record.data)
            except (ValueError, UnicodeDecodeError):
                acc.malformed += 1
                return
            acc.events.setdefault(topic, []).append((record.log_time, doc))
    elif isinstance(record, Schema):
        schemas[record.id] = record
    elif isinstance(record, Channel):
        channels[record.id] = record
        if record.topic not in acc.channels:
            sch = schemas.get(record.schema_id)
            acc.channels[record.topic] = {
                "schema": sch.name if sch else None,
                "schema_encoding": sch.encoding if sch else None,
                "message_encoding": record.message_encoding,
                "metadata": dict(record.metadata),
            }
            if sch is not None and sch.name == SIGNAL_SCHEMA_NAME:
                acc.signal_parts[record.topic] = []
                acc.signal_log[record.topic] = []


def resolve_log_paths(paths: Iterable[str | os.PathLike]) -> list[Path]:
    """The files of the given logs; ``OUT.mcap`` of a rotated recording means its parts
    ``OUT-0000.mcap``, ``OUT-0001.mcap``, ... in order."""
    out: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            parts = sorted(p.parent.glob(f"{p.stem}-[0-9][0-9][0-9][0-9]{p.suffix}"))
            if parts:
                out.extend(parts)
                continue
        out.append(p)
    return out


def read_log(paths: str | os.PathLike | Iterable[str | os.PathLike]) -> LogData:
    """Read one log, or the parts of one recording in order, into per-signal arrays."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    files = resolve_log_paths(paths)
    if not files:
        raise DataError("no log file given")
    acc = _Accumulator()
    reports = [_read_file(p, acc) for p in files]
    signals: dict[str, SignalTrace] = {}
    for topic, parts in acc.signal_parts.items():
        meta = acc.channels[topic]["metadata"]
        arr = np.frombuffer(b"".join(parts), dtype=SIGNAL_DTYPE)
        name = meta.get("name") or topic.rsplit("/", 1)[-1]
        key = name if name not in signals else topic
        signals[key] = SignalTrace(
            name=name,
            plane=meta.get("plane", ""),
            unit=meta.get("unit", ""),
            topic=topic,
            stamp=arr["stamp"].copy(),
            value=arr["value"].copy(),
            seq=arr["seq"].copy(),
            valid=arr["valid"].astype(bool),
            log_ns=np.asarray(acc.signal_log[topic], dtype=np.int64),
        )
    log = LogData([str(p) for p in files], signals, acc.events, acc.channels, reports, acc.malformed)
    units = {n: e.get("unit") for n, e in log.catalogue().items()}
    for tr in signals.values():
        if not tr.unit and isinstance(units.get(tr.name), str):
            tr.unit = units[tr.name]
    return log
