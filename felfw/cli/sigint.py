"""A Ctrl-C that a library swallowed, raised again where the command can see it.

Cython's module initialisation clears a KeyboardInterrupt raised inside it (inside the abc
registrations it makes): of 250 SIGINTs timed into `import numpy.random`, 13 were lost without
a trace. A command's imports happen while it runs (scipy, numpy.random and numba in `felfw
demo`'s calibration), so a Ctrl-C there could be ignored and the command ran to its end. The
handler installed here notes each SIGINT before it raises KeyboardInterrupt, as Python's own
does; a command's checkpoint() raises one that was noted but never reached the command."""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator

_noted = 0  # SIGINTs the handler raised KeyboardInterrupt for, since noted() began or the last checkpoint


def _note_and_raise(signum, frame) -> None:
    global _noted
    _noted += 1
    raise KeyboardInterrupt


@contextlib.contextmanager
def noted() -> Iterator[None]:
    """Python's Ctrl-C behaviour, each SIGINT noted, for the duration. Only in the main thread,
    and only in place of Python's default handler: one a caller installed stays."""
    global _noted
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    _noted = 0
    signal.signal(signal.SIGINT, _note_and_raise)
    try:
        yield
    finally:
        if signal.getsignal(signal.SIGINT) is _note_and_raise:
            signal.signal(signal.SIGINT, signal.default_int_handler)


def checkpoint() -> None:
    """Raise KeyboardInterrupt for a Ctrl-C noted since the last checkpoint. Call it only where
    no interrupt can have been caught and handled on the way: a noted one was then swallowed."""
    global _noted
    if _noted:
        _noted = 0
        raise KeyboardInterrupt
