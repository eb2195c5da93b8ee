"""The felfw command. Each subcommand lives in its own module with register(app)."""

from __future__ import annotations

import atexit
import importlib
import importlib.util
import logging
import os
import sys
import threading

import typer

from felfw.cli import sigint
from felfw.errors import Interrupted, RunFailed, UserError, one_line

app = typer.Typer(
    name="felfw",
    help="felfw: firmware framework for tractor front-end loaders.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

# Core commands first, then the ones later issues add; a module that isn't there is skipped.
CORE = ("run", "demo", "bus_tools", "config_cmd", "bench")
EXTENSIONS = ("sim", "esl", "esl_flow", "payload", "identify", "calibrate", "imu", "log", "plot", "sil", "safety", "view")


def _register_all() -> None:
    for name in CORE + EXTENSIONS:
        mod_name = f"felfw.cli.{name}"
        if name in EXTENSIONS and importlib.util.find_spec(mod_name) is None:
            continue
        module = importlib.import_module(mod_name)
        module.register(app)


def _setup_logging() -> None:
    level = logging.DEBUG if os.environ.get("FELFW_DEBUG") else logging.WARNING
    logging.basicConfig(level=level, format="felfw: %(levelname)s: %(message)s", stream=sys.stderr)


# Exit codes a script can rely on (README "Exit codes"); every error is one line on stderr.
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
def _fail(message: object, code: int) -> None:
    print(f"felfw: {one_line(message)}", file=sys.stderr)
    sys.exit(code)


_registered = False


def main(argv: list[str] | None = None) -> None:
    global _registered
    _setup_logging()
    try:
        if not _registered:  # once per process: a second call (tests run many in one) must not add them twice
            _register_all()
            _registered = True
        with sigint.noted():  # a Ctrl-C a library swallows can be raised again (felfw.cli.sigint)
            rc = app(args=argv, prog_name="felfw", standalone_mode=False)
    except UserError as exc:
        _fail(exc, EXIT_USAGE)
    except RunFailed as exc:
        _fail(exc, EXIT_FAILED)
    except Interrupted as exc:
        _fail(str(exc) or "interrupted", EXIT_INTERRUPTED)
    except KeyboardInterrupt:
        _fail("interrupted", EXIT_INTERRUPTED)
    except BrokenPipeError:
        sys.exit(EXIT_OK)
    except UnicodeDecodeError as exc:  # a reader that expected text met a binary file
        _fail(f"a binary file where text was expected ({exc.reason} at byte {exc.start})", EXIT_USAGE)
    except OSError as exc:  # the system refused (disk full, permissions): the command failed
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        _fail(f"{where}{exc.strerror or exc}", EXIT_FAILED)
    except Exception as exc:  # never a traceback for a user; FELFW_DEBUG=1 shows it
        _click_exit(exc)
        if os.environ.get("FELFW_DEBUG"):
            raise
        _fail(f"internal error: {type(exc).__name__}: {exc} (set FELFW_DEBUG=1 for the traceback)", EXIT_FAILED)
    if rc == EXIT_INTERRUPTED:  # typer's answer to a Ctrl-C its command did not handle: silent, without this
        _fail("interrupted", EXIT_INTERRUPTED)
    # with standalone_mode=False click returns typer.Exit(code)'s code instead of exiting
    sys.exit(rc if isinstance(rc, int) and not isinstance(rc, bool) else EXIT_OK)


def _click_exit(exc: Exception) -> None:
    """Usage errors, --help exits and aborts, from click or the copy of it that typer vendors."""
    name = type(exc).__name__
    if name == "Exit" and hasattr(exc, "exit_code"):
        sys.exit(exc.exit_code)
    if name == "Abort":  # click's name for a KeyboardInterrupt outside a command's own handling
        _fail("interrupted", EXIT_INTERRUPTED)
    if hasattr(exc, "show") and hasattr(exc, "exit_code"):
        exc.show()
        sys.exit(exc.exit_code)


def entry() -> None:
    """`python -m felfw.cli.main` (how the tests and the SIL rigs start felfw): main(),
    with an interrupted exit that keeps its code, 130.

    Once a KeyboardInterrupt has passed through exec() of a string, even one caught and handled,
    CPython (3.11 to 3.13, measured) ends a `-m` run by SIGINT after finalising, whatever the exit
    code: a parent then sees -2, not the README's 130. While importing, scipy's array_api_compat
    and numba's compiler run exec() of strings, so a Ctrl-C during `felfw demo`'s calibration
    landed there in 18 of 92 runs under load. The `felfw` script leaves by another path (Py_Exit)
    that keeps the code. So an interrupted exit here does the finalisation whose effects matter
    itself, as Py_FinalizeEx would, then leaves with 130: it joins the non-daemon threads (after
    threading's own atexit hooks), runs the atexit functions and flushes the standard streams."""
    try:
        main()
    except SystemExit as exc:
        if exc.code == EXIT_INTERRUPTED:
            _exit_keeping_code(EXIT_INTERRUPTED)
        raise


def _exit_keeping_code(code: int) -> None:
    threading._shutdown()  # what Py_FinalizeEx calls first: threading's atexit hooks, then the joins
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more can reach it
            pass
    os._exit(code)


if __name__ == "__main__":
    entry()
