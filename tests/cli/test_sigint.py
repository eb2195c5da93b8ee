"""felfw.cli.sigint: a Ctrl-C that a library swallows (Cython's module initialisation clears a
KeyboardInterrupt raised inside it) is noted and raised again at the command's checkpoint."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from felfw.cli import sigint

from .conftest import last_line


def _sigint_swallowed() -> None:
    """A SIGINT whose KeyboardInterrupt some code clears, as Cython's init does."""
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1.0)  # the handler runs at the first bytecode after the signal
    except KeyboardInterrupt:
        return
    raise AssertionError("the SIGINT never raised KeyboardInterrupt")


def test_a_swallowed_ctrl_c_is_raised_at_the_checkpoint_once():
    with sigint.noted():
        sigint.checkpoint()  # nothing noted: nothing raised
        _sigint_swallowed()
        with pytest.raises(KeyboardInterrupt):
            sigint.checkpoint()
        sigint.checkpoint()  # raised once, then forgotten
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_handler_someone_else_installed_stays():
    def theirs(signum, frame):
        raise KeyboardInterrupt

    before = signal.signal(signal.SIGINT, theirs)
    try:
        with sigint.noted():
            assert signal.getsignal(signal.SIGINT) is theirs
            _sigint_swallowed()
            sigint.checkpoint()  # theirs noted nothing
    finally:
        signal.signal(signal.SIGINT, before)


def test_the_demo_stops_on_a_ctrl_c_that_its_calibration_swallowed(tmp_path):
    """The demo's checkpoint after calibrating: an interrupt lost inside an import there ends the
    demo as one that surfaced would, with 130 and the old report folder untouched."""
    out = tmp_path / "report"
    (tmp_path / "swallowing.py").write_text(textwrap.dedent(f"""
        import sys
        from felfw.cli import demo, main as cli
        from tests.cli.test_sigint import _sigint_swallowed

        def calibrate_and_swallow(out, seed):
            _sigint_swallowed()
            return out / "payload-calibration.yaml"  # never read: the checkpoint comes first

        demo.calibrate_payload = calibrate_and_swallow
        sys.argv = ["felfw", "demo", "--out", {str(out)!r}, "--no-bus", "--json"]
        cli.entry()
    """))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(Path(__file__).resolve().parents[2])]))
    p = subprocess.run([sys.executable, "-m", "swallowing"], cwd=tmp_path, capture_output=True, text=True,
                       timeout=120, env=env)
    assert p.returncode == 130, p.stderr
    last_line(p.stderr, "interrupted before the report was written", "as it was")
    assert [f.name for f in tmp_path.iterdir() if f.name not in ("swallowing.py", "__pycache__")] == []  # no report
