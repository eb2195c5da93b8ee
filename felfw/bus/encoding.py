"""Payload encodings (docs/encodings.md).

Cyclic signals: 25 bytes, little-endian, declared as
``application/octet-stream;felfw/signal/v1``:

    offset size type     field
    0      8    float64  stamp   sample time, s (simulation or wall clock of the firmware)
    8      8    float64  value   in the signal's SI unit (the catalogue on fel/{machine}/meta)
    16     8    uint64   seq     per-signal sequence number, +1 on every write: gaps = losses
    24     1    uint8    valid   1 = usable, 0 = its writer failed or it went stale

Parameters, faults, statistics, the catalogue and lockstep ticks are JSON objects, declared
``application/json;felfw/<kind>/v1``.
"""

from __future__ import annotations

import json
import struct
from typing import Any, NamedTuple

SIGNAL_STRUCT = struct.Struct("<ddQB")
SIGNAL_SCHEMA = "felfw/signal/v1"
SIGNAL_SIZE = SIGNAL_STRUCT.size  # 25


class SignalSample(NamedTuple):
    stamp: float
    value: float
    seq: int
    valid: bool


def encode_signal(stamp: float, value: float, seq: int, valid: bool) -> bytes:
    return SIGNAL_STRUCT.pack(stamp, value, seq, 1 if valid else 0)


def decode_signal(payload: bytes) -> SignalSample:
    if len(payload) != SIGNAL_SIZE:
        raise ValueError(f"signal payload is {len(payload)} bytes, expected {SIGNAL_SIZE}")
    stamp, value, seq, valid = SIGNAL_STRUCT.unpack(payload)
    return SignalSample(stamp, value, seq, bool(valid))


def encode_json(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False, default=jsonable).encode()


def decode_json(payload: bytes) -> Any:
    return json.loads(payload)


def jsonable(obj: Any) -> Any:
    """json.dumps' default for arrays and pydantic models (the bus and the CLI's --json)."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if hasattr(obj, "model_dump"):
        return obj.model_dump(mode="json")
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def zenoh_encoding(kind: str):
    """The zenoh.Encoding for 'signal' or a JSON kind ('param', 'fault', 'stat', 'meta', 'tick')."""
    import zenoh

    if kind == "signal":
        return zenoh.Encoding.APPLICATION_OCTET_STREAM.with_schema(SIGNAL_SCHEMA)
    return zenoh.Encoding.APPLICATION_JSON.with_schema(f"felfw/{kind}/v1")
