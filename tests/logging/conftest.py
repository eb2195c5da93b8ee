import multiprocessing as mp
import signal
import subprocess
import sys
from contextlib import contextmanager

import pytest

from tests.core.conftest import felfw, free_port  # noqa: F401  (one copy of the CLI runner)

from .publisher import publish


@contextmanager
def publisher(rate_hz: float, duration_s: float):
    """A spawned stand-in firmware listening on a free loopback port; yields
    (endpoint, events, results queue)."""
    ctx = mp.get_context("spawn")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    events = {"matched": ctx.Event(), "halfway": ctx.Event()}
    results = ctx.Queue()
    proc = ctx.Process(target=publish, args=(endpoint, rate_hz, duration_s, events, results), daemon=True)
    proc.start()
    try:
        yield endpoint, events, results
    finally:
        proc.join(30)
        if proc.is_alive():
            proc.kill()
            proc.join(5)


def start_recorder(out, endpoint, *extra):
    """`felfw log record` in its own process, connected to the publisher."""
    return subprocess.Popen(
        [sys.executable, "-m", "felfw.cli.main", "log", "record", str(out), "--machine", "rig", "--connect", endpoint,
         "--json", *map(str, extra)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def stop_recorder(proc, sig=signal.SIGTERM, timeout=60):
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


@pytest.fixture
def tmp_log(tmp_path):
    return tmp_path / "run.mcap"
