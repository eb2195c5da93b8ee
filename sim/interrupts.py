"""Ctrl-C around code that must not be interrupted half way.

A KeyboardInterrupt raised inside llvmlite's object-cache callback (a ctypes callback) is
printed and lost there. Deferred, it is raised once the compiled code is loaded, where the
caller's own handling sees it. (One raised inside numba's compiler passes through exec() of a
string, after which CPython ends a `-m` run by SIGINT whatever its exit code:
felfw.cli.main.entry keeps the 130 for every such path.)"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """Workers started here inherit SIGINT ignored: a Ctrl-C reaches this process alone, which
    stops them itself (no KeyboardInterrupt tracebacks from every worker)."""
    try:
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@contextlib.contextmanager
def sigint_deferred() -> Iterator[None]:
    """A Ctrl-C inside the block is delivered to the handler that was installed before it, on
    the way out (KeyboardInterrupt for Python's default handler)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[tuple[int, object]] = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: pending.append((signum, frame)))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        if pending and callable(old):
            old(*pending[0])
