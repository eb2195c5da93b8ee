"""Shared pieces of the deploy tests: the deploy/ scripts as modules, a router process, clients."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from felfw.bus.session import free_port, wait_for  # noqa: F401 (the deploy tests import them from here)
from felfw.cli.sil import deploy_module  # noqa: F401 (the deploy scripts as modules, for the tests)

REPO = Path(__file__).resolve().parents[2]
DEPLOY = REPO / "deploy"


class RouterProcess:
    """deploy/router.py in its own process, as systemd runs it."""

    def __init__(self, config: Path, listen: list[str] | None = None, netns: str | None = None,
                 env: dict | None = None) -> None:
        cmd = [sys.executable, str(DEPLOY / "router.py"), "--config", str(config)]
        for ep in listen or []:
            cmd += ["--listen", ep]
        if netns:
            cmd = ["ip", "netns", "exec", netns, *cmd]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        line = self.proc.stdout.readline()
        if not line:
            err = self.proc.stderr.read()
            raise RuntimeError(f"router did not start: {err.strip()}")
        self.info = json.loads(line)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


@pytest.fixture
def zenoh_configs(tmp_path):
    """Rendered configs for every role, the router on a free loopback port."""
    render = deploy_module("zenoh/render.py")
    listen = f"tcp/127.0.0.1:{free_port()}"
    written = render.render_all(tmp_path / "zenoh", list(render.ROLES), listen)
    written["listen"] = listen
    return written


@pytest.fixture
def router(zenoh_configs):
    r = RouterProcess(zenoh_configs["router"])
    try:
        yield r
    finally:
        r.stop()


def open_client(config: Path, overrides: dict | None = None):
    import zenoh

    conf = zenoh.Config.from_file(str(config))
    for key, value in (overrides or {}).items():
        conf.insert_json5(key, json.dumps(value))
    return zenoh.open(conf)
