"""A full disk or a write error is reported and retried, and never stops the firmware."""

import errno
import os
import threading

import numpy as np
import pytest

from felfw.config import load_config
from felfw.logbook.info import log_info
from felfw.logbook.reader import read_log
from felfw.logbook.sink import RetryingFile
from felfw.logbook.table_recorder import TableRecorder
from felfw.logbook.writer import LogOptions
from felfw.runtime import run_stepped
from felfw.signals import Output, SignalTable

from .helpers import wait_for


class FlakyDisk:
    """os.write stand-in: refuses with ENOSPC while ``full`` is set, and writes at most
    ``chunk`` bytes a call (the kernel may accept part of a buffer)."""

    def __init__(self, chunk: int = 4096) -> None:
        self.full = threading.Event()
        self.chunk = chunk
        self.refused = 0

    def __call__(self, fd: int, view: memoryview) -> int:
        if self.full.is_set():
            self.refused += 1
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return os.write(fd, view[: self.chunk])


def test_the_sink_retries_the_same_bytes_until_the_disk_has_room(tmp_path):
    calls = {"n": 0}
    disk = FlakyDisk(chunk=1000)

    def write(fd, view):
        calls["n"] += 1
        if 2 <= calls["n"] <= 4:  # the 2nd-4th calls find the disk full
            disk.full.set()
        else:
            disk.full.clear()
        return disk(fd, view)

    messages = []
    sink = RetryingFile(tmp_path / "s.bin", on_error=messages.append, write=write)
    data = bytes(range(256)) * 40  # 10240 bytes: 11 partial writes
    assert sink.write(data) == len(data)
    sink.close()
    assert (tmp_path / "s.bin").read_bytes() == data  # byte-exact, nothing doubled or skipped
    assert sink.errors == 3 and sink.tell() == len(data)
    assert len(messages) == 3 and all(str(tmp_path / "s.bin") in m and "No space left" in m for m in messages)


def _table(n):
    table = SignalTable()
    return [table.declare(Output(name, "rad"), "fw") for name in ("theta1", "theta2", "gamma")][:n]


def test_a_full_disk_costs_counted_samples_and_the_log_proves_exactly_which(tmp_path):
    disk = FlakyDisk()
    sigs = _table(3)
    path = tmp_path / "full.mcap"
    rec = TableRecorder(str(path), "rig", sigs, LogOptions(chunk_bytes=8192, chunk_interval_s=0.05),
                        capacity=500, write=disk)
    rec.start()
    assert wait_for(lambda: rec.recorder.log is not None)

    def tick(k):
        for s in sigs:
            s.set(0.001 * k, 0.001 * k)
        return rec.sample(0.001 * k)

    def paced(ks):  # the disk is fine: never more in the queue than it holds
        for k in ks:
            assert tick(k)
            if k % 200 == 0:
                assert wait_for(lambda: rec.recorder.status()["queue_depth"] == 0)

    paced(range(1, 1001))
    disk.full.set()
    accepted = [tick(k) for k in range(1001, 4001)]  # disk full: the tick goes on regardless
    assert wait_for(lambda: not rec.recorder.healthy)
    status = rec.recorder.status()
    assert status["write_errors"] >= 1 and "No space left on device" in status["last_error"]
    disk.full.clear()
    assert wait_for(lambda: rec.recorder.healthy and rec.recorder.status()["queue_depth"] == 0)
    paced(range(4001, 5001))
    final = rec.close()

    dropped_ticks = accepted.count(False)
    # the queue holds 500 ticks; the writer also takes up to one 8 KiB chunk (~45 ticks) into
    # memory before that chunk has to go to the full disk
    assert 3000 - 500 - 100 <= dropped_ticks <= 3000 - 500
    assert final["dropped_queue"] == 3 * dropped_ticks
    info = log_info(read_log(path))
    assert info["complete"]
    # the sequence numbers show exactly the samples the logger said it dropped
    assert info["lost"] == final["dropped_queue"]
    for name in ("theta1", "theta2", "gamma"):
        s = info["signals"][name]
        assert s["count"] + s["lost"] == 5000 and (s["first_seq"], s["last_seq"]) == (1, 5000)
    assert info["logger"]["write_errors"] >= 1 and disk.refused >= 1


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_disk_that_never_recovers_is_given_up_at_close_without_raising(tmp_path):
    target = tmp_path / "dead.mcap"
    target.symlink_to("/dev/full")  # every write: ENOSPC from the kernel
    sigs = _table(2)
    rec = TableRecorder(str(target), "rig", sigs, capacity=100).start()
    for k in range(1, 301):
        for s in sigs:
            s.set(1.0, k * 0.01)
        rec.sample(k * 0.01)
    assert wait_for(lambda: not rec.recorder.healthy)
    status = rec.close(timeout_s=0.3)
    assert not rec.recorder.running
    assert status["write_errors"] >= 1 and not status["writing_ok"]
    assert "No space left on device" in status["last_error"]
    assert status["dropped_queue"] == 2 * 200  # 300 ticks, room for 100
    assert status["written"] == 0


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_the_firmware_runs_every_tick_with_the_log_on_a_full_disk(tmp_path):
    target = tmp_path / "fw.mcap"
    target.symlink_to("/dev/full")
    cfg = load_config(overrides={"plugins": {
        "joy": {"type": "core.constant", "params": {"signal": "joy_boom", "value": 0.3}},
        "manual": {"type": "core.manual", "params": {"sections": ["boom"]}},
        "log": {"type": "log.mcap", "params": {"path": str(target), "close_timeout_s": 0.2}},
    }})
    result = run_stepped(cfg, 2.0, record=["u1"])
    assert result.report["ticks"] == int(2.0 * cfg.scheduler.rate_hz)
    codes = {(f["plugin"], f["code"]) for f in result.faults}
    assert ("log", "log.write_error") in codes
    assert not any(c.startswith("plugin.") for _, c in codes)  # the logger itself never failed
    # the boom section got the driver's command on every tick (a logger fault is no valve fault)
    assert np.array_equal(result.trace["u1"], np.full(result.t.size, 0.3))
    assert result.report["log"]["write_errors"] >= 1
