"""The standalone logger (`felfw log record`) against a firmware in another process.

Acceptance (issue 9): every signal at 1 kHz recorded with zero lost samples, proved by the
sequence numbers; a SIGKILLed logger leaves a file readable up to its last chunk; the file
opens with the mcap library and lists a schema for every channel.
"""

import json
import signal
import time

import pytest
from mcap.reader import make_reader

from felfw.logbook.info import log_info
from felfw.logbook.reader import read_log
from felfw.logbook.recover import recover

from .conftest import publisher, start_recorder, stop_recorder
from .publisher import SIGNALS

RATE_HZ = 1000.0


def _record(tmp_log, duration_s):
    with publisher(RATE_HZ, duration_s) as (endpoint, events, results):
        rec = start_recorder(tmp_log, endpoint)
        try:
            assert events["matched"].wait(60), "the recorder never subscribed"
            done = results.get(timeout=duration_s + 120)
            assert "error" not in done, done
            time.sleep(1.0)  # the last samples are in flight for a few ms
        finally:
            code, out, err = stop_recorder(rec)
    assert code == 0, err
    return done, json.loads(out)


@pytest.mark.parametrize("duration_s", [
    5.0,
    pytest.param(60.0, marks=pytest.mark.slow),
])
def test_records_every_signal_at_1khz_with_zero_loss(tmp_log, duration_s):
    done, status = _record(tmp_log, duration_s)
    ticks = done["ticks"]
    assert done["signals"] == len(SIGNALS) >= 30

    info = log_info(read_log(tmp_log))
    assert info["complete"]
    assert info["lost"] == 0 and info["gaps"] == 0 and info["duplicates"] == 0
    assert status["dropped_queue"] == 0 and status["write_errors"] == 0
    assert set(info["signals"]) == {n for n, *_ in SIGNALS}
    for name, s in info["signals"].items():
        # every sample the firmware published, from seq 1 to the last tick
        assert (s["count"], s["first_seq"], s["last_seq"]) == (ticks, 1, ticks), name
        assert s["rate_hz"] == pytest.approx(RATE_HZ, rel=1e-6), name
    units = {n: u for n, u, _, _ in SIGNALS}
    assert all(s["unit"] == units[n] for n, s in info["signals"].items())  # from the catalogue
    assert info["signals"]["u1"]["topic"] == "fel/rig/cmd/u1"
    assert info["signals"]["payload_kg"]["topic"] == "fel/rig/sim/truth/payload_kg"
    assert len(info["faults"]) == done["faults"]
    assert info["events"]["fel/rig/meta"] >= 1

    # the mcap library (seeking reader, summary) sees a schema for every channel
    with open(tmp_log, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        assert all(c.schema_id in summary.schemas for c in summary.channels.values())
        assert {summary.schemas[c.schema_id].name for c in summary.channels.values()} == {
            "felfw/msg/Signal", "felfw/fault/v1", "felfw/meta/v1", "felfw/logger/v1"}
        assert summary.statistics.message_count == info["messages"]
        assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}


def _samples_on_disk(path, at_least: int, timeout_s: float) -> int:
    """The fewest samples of any signal in the closed chunks of the log being written, once that
    is at least `at_least` (or what it is when timeout_s runs out)."""
    deadline = time.monotonic() + timeout_s
    while True:
        n = 0
        if path.exists():
            try:
                counts = [s["count"] for s in log_info(read_log(path))["signals"].values()]
                n = min(counts) if len(counts) == len(SIGNALS) else 0
            except Exception:  # the first chunk is not closed yet
                n = 0
        if n >= at_least or time.monotonic() > deadline:
            return n
        time.sleep(0.1)


def test_sigkill_leaves_the_log_readable_up_to_its_last_chunk(tmp_path):
    out = tmp_path / "killed.mcap"
    with publisher(RATE_HZ, 6.0) as (endpoint, events, results):
        rec = start_recorder(out, endpoint, "--chunk-interval", "0.2")
        try:
            assert events["matched"].wait(60), "the recorder never subscribed"
            assert events["halfway"].wait(60)
            # kill it once it has written half of what was published by then: a loaded VM can hold
            # the recorder seconds behind the publisher (412 of 3000 samples on disk at halfway,
            # with four CPU hogs), and what is only in its memory is not what this test is about
            on_disk = _samples_on_disk(out, at_least=int(0.5 * RATE_HZ * 3.0), timeout_s=60.0)
        finally:
            code, _, _ = stop_recorder(rec, signal.SIGKILL)
        assert code == -signal.SIGKILL
        done = results.get(timeout=60)
        assert "error" not in done, done

    # without footer and summary the mcap seeking reader has no index to work from
    log = read_log(out)
    (report,) = log.files
    assert not report.complete
    assert report.chunks >= 5 and report.corrupt_chunks == 0
    # what is lost is at most the chunk that was being written when the process died
    assert report.unread_bytes <= report.largest_chunk_bytes

    info = log_info(log)
    assert set(info["signals"]) == {n for n, *_ in SIGNALS}
    counts = [s["count"] for s in info["signals"].values()]
    # all signals of a tick are in the same chunk or the next: the cut is clean across signals
    assert max(counts) - min(counts) <= 1
    assert info["lost"] == 0 and all(s["first_seq"] == 1 for s in info["signals"].values())
    # every sample that was in a closed chunk before the kill is still read after it
    assert min(counts) >= on_disk >= 0.5 * RATE_HZ * 3.0

    # and the recovered copy is a complete file the mcap library indexes like any other
    fixed = tmp_path / "fixed.mcap"
    rep = recover(out, fixed)
    assert rep["messages"] == info["messages"]
    with open(fixed, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary.statistics.message_count == info["messages"]
        assert all(c.schema_id in summary.schemas for c in summary.channels.values())
    again = log_info(read_log(fixed))
    assert again["complete"] and again["signals"]["theta1"]["count"] == info["signals"]["theta1"]["count"]
