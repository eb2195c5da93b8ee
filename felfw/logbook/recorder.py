"""The logger's engine: a bounded queue in front of one background writer thread.

Producers (the firmware tick, Zenoh's callback threads) only ever append to the queue; they
never wait for the disk. When the queue is full the item is dropped and counted, never lost
silently: the count goes into the log itself (``felfw/logger/status``, once a second and at
the end), into :meth:`BackgroundRecorder.status`, and the sequence numbers of the dropped
samples show up as gaps in ``felfw log info``.

The writer thread owns the :class:`~felfw.logbook.writer.RotatingLog`: it opens it (so a disk
that is full from the start delays only the thread), turns queue items into messages through
a *handler*, closes chunks on time, rotates, and writes the status. A write error blocks the
thread inside the retrying sink while the queue absorbs what it can.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any, Callable, Protocol

from felfw.bus.encoding import encode_json
from felfw.clock import HANDOVER_POLL_S
from felfw.errors import UserError
from felfw.logbook.schemas import LOGGER_STATUS_TOPIC
from felfw.logbook.sink import SinkAborted
from felfw.logbook.writer import RotatingLog, WriteHealth

DEFAULT_CAPACITY = 200_000  # items; ~7 s of 30 signals at 1 kHz
# Items written between GIL releases: ~0.3-1 ms of work, so the tick thread never waits
# for the writer for long (CPython would only force a switch after 5 ms).
BATCH = 128
OPEN_RETRY_S = 1.0


class ItemHandler(Protocol):
    """Turns one queue item into log messages (runs on the writer thread)."""

    def handle(self, log: RotatingLog, item: Any) -> int:
        """Write the item; returns how many messages it wrote."""

    def counters(self) -> dict[str, int]: ...


class BackgroundRecorder:
    def __init__(
        self,
        open_log: Callable[[WriteHealth], RotatingLog],
        handler: ItemHandler,
        capacity: int = DEFAULT_CAPACITY,
        status_interval_s: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
        wall_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        if capacity < 1:
            raise UserError(f"logger queue capacity {capacity}: must be at least 1")
        self._open_log = open_log
        self.handler = handler
        self.capacity = capacity
        self._queue: deque = deque()
        self._status_interval_s = status_interval_s
        self._clock = clock
        self._wall_ns = wall_ns
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="felfw-logger", daemon=True)
        self.log: RotatingLog | None = None
        self.health = WriteHealth()  # the log's, from before it exists (its header may hit a full disk)
        # counters (samples): dropped_queue is written by producers, the rest by the writer thread
        self.dropped_queue = 0
        self.processed = 0  # messages written
        self.dropped_at_close = 0  # queue items left when the disk still failed at shutdown
        self.internal_errors = 0
        self.open_errors = 0
        self.last_error: str | None = None
        self.max_depth = 0

    # -- producer side (any thread, never blocks) -------------------------------------------
    def offer(self, item: Any, samples: int = 1) -> bool:
        """Queue ``item`` (holding ``samples`` samples, counted if it has to be dropped)."""
        q = self._queue
        if len(q) >= self.capacity:
            self.dropped_queue += samples
            return False
        q.append(item)
        return True

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> "BackgroundRecorder":
        self._thread.start()
        return self

    def close(self, timeout_s: float = 5.0) -> dict[str, Any]:
        """Write what is queued, finish the file and stop. If the disk is still failing after
        ``timeout_s`` the thread is told to give up: what is left is counted as
        ``dropped_at_close`` and the file stays readable up to its last chunk."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                self.health.abort.set()
                self._thread.join(timeout_s)
        return self.status()

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    @property
    def healthy(self) -> bool:
        """False while writes fail (disk full, I/O error) or the file cannot be opened."""
        return not self.health.failing and (self.log is not None or self.open_errors == 0)

    def status(self) -> dict[str, Any]:
        h = self.health
        return {
            "written": self.processed,
            "dropped_queue": self.dropped_queue,
            "dropped_at_close": self.dropped_at_close,
            "queue_depth": len(self._queue),
            "max_queue_depth": self.max_depth,
            "write_errors": h.write_errors + self.open_errors,
            "internal_errors": self.internal_errors,
            "writing_ok": self.healthy,
            "last_error": h.last_error or self.last_error,
            "files": list(h.files),
            **self.handler.counters(),
        }

    # -- writer thread --------------------------------------------------------------------------
    def _run(self) -> None:
        if not self._open():
            self.dropped_at_close += len(self._queue)
            self._queue.clear()
            return
        log = self.log
        q = self._queue
        next_status = self._clock() + self._status_interval_s
        try:
            while True:
                depth = len(q)
                if depth > self.max_depth:
                    self.max_depth = depth
                for _ in range(min(depth, BATCH)):
                    item = q.popleft()
                    try:
                        self.processed += self.handler.handle(log, item)
                    except SinkAborted:
                        raise
                    except Exception as exc:  # a bug must not kill the logger: count it, go on
                        self.internal_errors += 1
                        self.last_error = f"logger: {type(exc).__name__}: {exc}"
                now = self._clock()
                log.housekeeping(now)
                if now >= next_status:
                    self._write_status(log)
                    next_status = now + self._status_interval_s
                if not q:
                    if self._stop.is_set():
                        break
                    time.sleep(HANDOVER_POLL_S)  # nobody wakes the writer (felfw.clock): it looks again
                else:
                    time.sleep(0)  # hand the GIL to the tick if it is waiting
            self._write_status(log)
            log.finish()
        except SinkAborted as exc:
            self.last_error = str(exc)
            self.dropped_at_close += len(q)
            q.clear()

    def _open(self) -> bool:
        while True:
            try:
                self.log = self._open_log(self.health)
                return True
            except (UserError, OSError) as exc:
                self.open_errors += 1
                self.last_error = str(exc)
            if self._stop.wait(OPEN_RETRY_S):
                return False

    def _write_status(self, log: RotatingLog) -> None:
        now_ns = self._wall_ns()
        log.add(LOGGER_STATUS_TOPIC, "logger", {}, now_ns, now_ns, 0, encode_json(self.status()))
