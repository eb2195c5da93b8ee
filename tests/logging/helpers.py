"""Writing small logs directly (no bus) for the writer, reader, info and export tests."""

from __future__ import annotations


from felfw.bus.encoding import encode_signal
from felfw.bus.keys import signal_key
from felfw.bus.session import wait_for as _wait_for
from felfw.logbook.schemas import signal_message
from felfw.logbook.writer import RotatingLog


def add_sample(log: RotatingLog, name: str, t: float, value: float, seq: int, valid: bool = True,
               unit: str = "rad", plane: str = "sig", machine: str = "rig") -> None:
    log.add(signal_key(machine, plane, name), "signal", {"name": name, "plane": plane, "unit": unit},
            1_700_000_000_000_000_000 + int(round(t * 1e9)), int(round(t * 1e9)), seq,
            signal_message(encode_signal(t, value, seq, valid)))


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def wait_for(pred, timeout: float = 30.0) -> bool:
    """The recorder's thread on a loaded machine: a longer bound, a finer poll."""
    return _wait_for(pred, timeout, 0.01)
