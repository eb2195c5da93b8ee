"""Run the felfw CLI in this process, as the payload and identify tests do (faster than a
subprocess; the error path still goes through main's one-line handling)."""

from __future__ import annotations

import pytest

from felfw.cli.main import main


def run_felfw(capsys, *args) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of `felfw ARGS`."""
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err
