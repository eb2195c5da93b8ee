"""The byte sink under the MCAP writer: a file that retries failed writes instead of raising.

A full disk, a pulled USB stick or an I/O error must neither crash the firmware nor corrupt
the log. Every write goes straight to the kernel (no user-space buffer, so a SIGKILL loses
nothing that was handed over); when the kernel refuses (ENOSPC, EIO, ...) the error is
counted and reported through ``on_error`` (one line naming the file), and the *same remaining bytes* are retried with
back-off, so once the disk has room again the file continues byte-exact. Only ``abort()``
(asked for at shutdown) ends the retrying: the write then raises :class:`SinkAborted` and the
file is left as a valid MCAP prefix, which the recovery reader reads up to its last chunk.

The retries block the thread that writes (the logger's background thread), never the tick:
the logger's bounded queue absorbs the stall and counts what it has to drop.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Callable

BACKOFF_START_S = 0.02
BACKOFF_MAX_S = 1.0


class SinkAborted(OSError):
    """The sink gave up retrying because the logger is shutting down."""


class RetryingFile:
    """A write-only, append-only file object for ``mcap.writer.Writer``."""

    def __init__(
        self,
        path: str | os.PathLike,
        on_error: Callable[[str], None] | None = None,
        on_recovered: Callable[[], None] | None = None,
        fsync_interval_s: float | None = 1.0,
        write: Callable[[int, memoryview], int] = os.write,
        abort: threading.Event | None = None,
    ) -> None:
        self.path = os.fspath(path)
        self._on_error = on_error
        self._on_recovered = on_recovered
        self._fsync_interval_s = fsync_interval_s
        self._write = write  # injectable so tests can make the kernel refuse on purpose
        self._abort = abort if abort is not None else threading.Event()
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pos = 0
        self._last_fsync = time.monotonic()
        self.errors = 0
        self.last_error: str | None = None
        self.failing = False

    # -- the file-object surface the mcap writer uses ------------------------------------
    def write(self, data: bytes) -> int:
        view = memoryview(data)
        delay = BACKOFF_START_S
        while view:
            if self._abort.is_set():
                raise SinkAborted(f"{self.path}: gave up writing {len(view)} bytes at shutdown")
            try:
                n = self._write(self._fd, view)
            except InterruptedError:
                continue
            except OSError as exc:
                self._failed(exc)
                self._abort.wait(delay)
                delay = min(2 * delay, BACKOFF_MAX_S)
                continue
            view = view[n:]
            self._pos += n
        if self.failing:
            self.failing = False
            if self._on_recovered is not None:
                self._on_recovered()
        self._maybe_fsync()
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered in user space."""

    def close(self) -> None:
        if self._fd < 0:
            return
        try:
            if self._fsync_interval_s is not None and not self._abort.is_set():
                os.fsync(self._fd)
        except OSError as exc:
            self._failed(exc)
        finally:
            os.close(self._fd)
            self._fd = -1

    def _failed(self, exc: OSError) -> None:
        self.errors += 1
        self.failing = True
        self.last_error = f"{self.path}: {exc.strerror or exc}"
        if self._on_error is not None:
            self._on_error(self.last_error)

    def _maybe_fsync(self) -> None:
        # Page cache survives a killed process; fsync bounds what a power cut can take.
        if self._fsync_interval_s is None:
            return
        now = time.monotonic()
        if now - self._last_fsync >= self._fsync_interval_s:
            self._last_fsync = now
            try:
                os.fsync(self._fd)
            except OSError as exc:
                self._failed(exc)
