"""Ctrl-C, in a real process: `felfw run --sim --realtime` and `felfw demo` stop the loop, print
the summary so far (--json: the object with "interrupted": true) and exit 130; the demo's report
folder is complete or as it was, never half written. While the firmware runs, `felfw echo`
refuses an unknown signal by name instead of waiting for it."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from felfw.bus.session import make_config, open_session, wait_for
from felfw.cli.bus_tools import fetch_catalogue

from .conftest import FELFW, felfw, last_line, one_line_error, write_yaml

pytestmark = pytest.mark.timeout(120)


def _as_from_a_terminal() -> None:
    """Ctrl-C as a terminal gives it: a test runner started in the background (a CI job, `cmd &`)
    hands its children SIGINT ignored, and a Python started so never installs its handler."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _firmware_up(endpoint: str, proc: subprocess.Popen, timeout: float = 60) -> bool:
    session = open_session(make_config("peer", [], [endpoint]))
    try:
        return wait_for(lambda: proc.poll() is None and bool(fetch_catalogue(session, "*")), timeout, 0.3)
    finally:
        session.close()


def test_ctrl_c_on_a_realtime_run_reports_so_far_and_echo_refuses_unknown_names(capsys, tmp_path, endpoint):
    layer = write_yaml(tmp_path / "bus.yaml", {"bus": {"listen": [endpoint]}})
    fw = subprocess.Popen([*FELFW, "run", "--sim", "--realtime", "--duration", "60", "-c", layer, "--json"],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          preexec_fn=_as_from_a_terminal)
    try:
        assert _firmware_up(endpoint, fw), "the firmware never answered"
        code, _, err = felfw(capsys, "echo", "nosuchsignal", "--connect", endpoint)
        assert code == 2
        one_line_error(err, "unknown signal 'nosuchsignal'")
        code, _, err = felfw(capsys, "echo", "thetal", "--connect", endpoint)  # a typo
        assert code == 2
        one_line_error(err, "unknown signal 'thetal'", "did you mean", "theta1")
        code, out, err = felfw(capsys, "echo", "theta1", "-n", "3", "--json", "--connect", endpoint)
        assert code == 0 and len(json.loads(out)["samples"]) == 3, err
        fw.send_signal(signal.SIGINT)
        out, err = fw.communicate(timeout=60)
    finally:
        if fw.poll() is None:
            fw.kill()
            fw.wait()
    assert fw.returncode == 130, err
    report = json.loads(out)
    assert report["interrupted"] is True and report["ticks"] > 0 and report["clock"] == "wall"
    assert not any(p["failed"] for p in report["plugins"].values())  # stopped, not broken
    last_line(err, "interrupted after", "report so far is on stdout")


def _stderr_until(proc: subprocess.Popen, text: str) -> None:
    while True:
        line = proc.stderr.readline()
        assert line, f"the process ended before printing {text!r}"
        if text in line:
            return


def test_ctrl_c_on_the_demo_leaves_a_whole_report_or_none(tmp_path):
    from felfw.logbook.reader import read_log

    out = tmp_path / "report"
    # while calibrating: nothing is written, no partial folder is left
    demo = subprocess.Popen([*FELFW, "demo", "--out", out, "--no-bus", "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_as_from_a_terminal)
    try:
        _stderr_until(demo, "1/3 calibrating")
        time.sleep(0.5)
        demo.send_signal(signal.SIGINT)
        _, err = demo.communicate(timeout=60)
    finally:
        if demo.poll() is None:
            demo.kill()
    assert demo.returncode == 130, err  # -2 would be a SIGINT that no Python handler saw: err says where
    last_line(err, "interrupted", "as it was")
    assert list(tmp_path.iterdir()) == []
    # while running: the report of the run so far, complete (figure, summary, a readable log)
    demo = subprocess.Popen([*FELFW, "demo", "--out", out, "--no-bus", "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_as_from_a_terminal)
    try:
        _stderr_until(demo, "2/3 running")
        partial = lambda: [p for p in tmp_path.glob(".report.partial-*/run.mcap") if p.stat().st_size > 20000]  # noqa: E731
        assert wait_for(lambda: partial() or demo.poll() is not None, 60, 0.05)
        demo.send_signal(signal.SIGINT)
        stdout, err = demo.communicate(timeout=120)
    finally:
        if demo.poll() is None:
            demo.kill()
    assert demo.returncode == 130, err
    summary = json.loads(stdout)
    assert summary["interrupted"] is True and 0 < summary["sim_s"] < 40
    assert json.loads((out / "summary.json").read_text())["interrupted"] is True
    assert (out / "report.png").stat().st_size > 10000
    assert read_log([out / "run.mcap"]).signal("u2").value.size == summary["ticks"]  # every tick it ran, logged
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]
    last_line(err, "interrupted after", "report of the run so far")


# A command interrupted inside exec() of a string, as scipy's and numba's imports can be. Before
# it ends, a non-daemon thread is still working and stdout holds an unflushed line.
_INTERRUPTED_IN_EXEC = textwrap.dedent("""
    import atexit, sys, threading, time
    from felfw.cli import main as cli
    from felfw.errors import Interrupted

    atexit.register(lambda: print("atexit ran", file=sys.stderr))

    @cli.app.command("interrupted-in-exec")
    def interrupted_in_exec() -> None:
        threading.Thread(target=lambda: (time.sleep(0.3), print("worker finished"))).start()
        print("the report so far", end="")
        try:
            exec("raise KeyboardInterrupt")
        except KeyboardInterrupt:  # as felfw demo handles a Ctrl-C while calibrating
            raise Interrupted("interrupted inside exec()") from None

    sys.argv = ["felfw", "interrupted-in-exec"]
    getattr(cli, ENTRY)()
""")


def _interrupted_in_exec(tmp_path, entry: str) -> subprocess.CompletedProcess:
    (tmp_path / f"through_{entry}.py").write_text(_INTERRUPTED_IN_EXEC.replace("ENTRY", repr(entry)))
    # run as a module, as these tests run felfw: a script file leaves by another path (Py_Exit), where
    # CPython keeps the code
    return subprocess.run([sys.executable, "-m", f"through_{entry}"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60)


def test_an_interrupt_that_passed_through_exec_of_a_string_still_exits_130(tmp_path):
    """CPython kills a process by SIGINT after finalising once a KeyboardInterrupt has passed
    through exec() of a string, caught or not: the demo's Ctrl-C during calibration gave -2 in
    18 of 92 runs under load. felfw's entry point keeps 130, and loses nothing on the way out."""
    plain = _interrupted_in_exec(tmp_path, "main")  # main() alone: what CPython does with sys.exit(130)
    assert plain.returncode == -signal.SIGINT, (
        f"CPython no longer overrides the exit code after an interrupt in exec() (got {plain.returncode}): "
        "felfw.cli.main.entry's own exit can go")
    p = _interrupted_in_exec(tmp_path, "entry")
    assert p.returncode == 130, p.stderr
    assert p.stdout == "the report so farworker finished\n"  # flushed, and the thread joined before the exit
    assert "atexit ran" in p.stderr
    last_line(p.stderr.replace("atexit ran\n", ""), "interrupted inside exec()")


def test_a_ctrl_c_that_a_command_does_not_handle_still_says_interrupted(tmp_path):
    """typer turns a KeyboardInterrupt out of a command into exit 130 and prints nothing; felfw
    keeps the code and names it in one line, as for every other exit."""
    (tmp_path / "unhandled.py").write_text(textwrap.dedent("""
        import sys
        from felfw.cli import main as cli

        @cli.app.command("unhandled")
        def unhandled() -> None:
            raise KeyboardInterrupt

        sys.argv = ["felfw", "unhandled"]
        cli.entry()
    """))
    p = subprocess.run([sys.executable, "-m", "unhandled"], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert p.returncode == 130, p.stderr
    assert one_line_error(p.stderr, "interrupted") == "felfw: interrupted"
