"""deploy/install.sh staged into a temporary root (--root): the venv with the wheel, the config
layers read through FELFW_DEPLOY_DIR, the machine's own layer, the Zenoh configs per role.

Apt, users, chown and systemctl are what --root skips; everything else runs for real,
including the installed felfw validating the layered config the firmware unit will load.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from tests.deploy.conftest import REPO

INSTALL = REPO / "deploy" / "install.sh"


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The felfw wheel, built from a copy of the sources (no build/ left in the checkout)."""
    src = tmp_path_factory.mktemp("src")
    for item in ("felfw", "plugins", "sim"):
        shutil.copytree(REPO / item, src / item, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for item in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / item, src / item)
    out = tmp_path_factory.mktemp("dist")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (whl,) = out.glob("felfw-*.whl")
    return whl


def install(root: Path, *args: str, wheel: Path | None = None) -> subprocess.CompletedProcess:
    cmd = ["bash", str(INSTALL), "--root", str(root), "--system-site-packages", *args]
    if wheel is not None:
        cmd += ["--wheel", str(wheel)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


def env_file(root: Path) -> dict[str, str]:
    lines = (root / "etc/felfw/felfw.env").read_text().splitlines()
    return dict(line.split("=", 1) for line in lines if line and not line.startswith("#"))


@pytest.fixture(scope="module")
def staged(tmp_path_factory, wheel) -> Path:
    root = tmp_path_factory.mktemp("root")
    proc = install(root, "--loader", "RL-60", "--implement", "pallet-fork", "--machine-name", "cab-17", wheel=wheel)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return root


def installed_python(root: Path, code: str) -> str:
    """Run code in the installed venv with the environment the units get from felfw.env."""
    env = {**os.environ, "FELFW_DEPLOY_DIR": str(root / "opt/felfw/deploy")}
    proc = subprocess.run([str(root / "opt/felfw/venv/bin/python"), "-c", code], capture_output=True, text=True,
                          env=env, cwd=root, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_installed_firmware_loads_the_layered_config_from_the_deploy_copy(staged):
    env = env_file(staged)
    assert env == {"FELFW_DEPLOY_DIR": "/opt/felfw/deploy", "FELFW_LOADER": "RL-60", "FELFW_IMPLEMENT": "pallet-fork",
                   "FELFW_MACHINE_LAYER": "cab-example", "FELFW_MACHINE_NAME": "cab-17"}
    out = installed_python(staged, f"""
import json, felfw
from felfw.config import load_config
from felfw.drivers.can_codec import CanDatabase
cfg = load_config(loader="RL-60", implement="pallet-fork", files=["cab-example", "{staged}/etc/felfw/machine.yaml"])
print(json.dumps({{"felfw": felfw.__file__, "machine": cfg.machine.name, "FM_m": cfg.loader.FM_m,
                  "ME_m": cfg.implement.ME_m, "bus": cfg.bus.config_file, "rt": cfg.scheduler.realtime.priority,
                  "plugins": {{n: p.type for n, p in cfg.plugins.items()}},
                  "dbc": str(CanDatabase().path), "frames": len(CanDatabase().by_id)}}))
""")
    got = json.loads(out)
    # the wheel's felfw, not the checkout's editable install
    assert got["felfw"].startswith(str(staged / "opt/felfw/venv"))
    assert got["machine"] == "cab-17" and got["bus"] == "/etc/felfw/zenoh/firmware.json5" and got["rt"] == 80
    # the standard firmware (machines/firmware.yaml, via extends) fed by the cab's drivers
    assert got["plugins"] == {"flow_limit": "safety.flow_limit", "manual": "core.manual", "gamma": "esl.gamma",
                              "esl": "esl.controller",
                              "watchdog": "safety.watchdog", "sensors": "can.sensors", "imu": "imu.xsens",
                              "valves": "can.valves", "sd_notify": "core.sd_notify"}
    assert got["dbc"] == str(staged / "opt/felfw/deploy/can/felfw.dbc") and got["frames"] >= 5
    # the loader and implement layers are RL-60's and the pallet fork's, not the defaults
    from felfw.config import load_config

    default = load_config()
    mine = load_config(loader="RL-60", implement="pallet-fork")
    assert (got["FM_m"], got["ME_m"]) == (mine.loader.FM_m, mine.implement.ME_m)
    assert (got["FM_m"], got["ME_m"]) != (default.loader.FM_m, default.implement.ME_m)


def test_zenoh_credentials_per_role_with_tight_modes_and_no_plant_account(staged):
    zdir = staged / "etc/felfw/zenoh"
    users = [line.split(":", 1)[0] for line in (zdir / "credentials.txt").read_text().splitlines()]
    assert users == ["firmware", "logger", "tool"]  # a cab computer has no plant account
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in zdir.iterdir()}
    assert modes == {"credentials.txt": 0o600, "router.json5": 0o640, "firmware.json5": 0o640,
                     "logger.json5": 0o640, "tool.json5": 0o640}
    router = (zdir / "router.json5").read_text()
    assert 'dictionary_file: "/etc/felfw/zenoh/credentials.txt"' in router  # the installed path
    assert '"tcp/127.0.0.1:7447"' in router and "@" not in router.split("usrpwd")[1].split("}")[0]
    firmware = (zdir / "firmware.json5").read_text()
    assert 'user: "firmware"' in firmware and 'mode: "client"' in firmware
    units = sorted(p.name for p in (staged / "etc/systemd/system").iterdir())
    assert units == ["felfw-can0.service", "felfw-firmware.service", "felfw-logger.service", "felfw-router.service",
                     "felfw.target"]
    assert (staged / "etc/udev/rules.d/70-felfw-imu.rules").is_file()


def test_rerun_keeps_passwords_machine_layer_and_previous_choices(staged, wheel):
    zdir = staged / "etc/felfw/zenoh"
    before = (zdir / "credentials.txt").read_text()
    machine = staged / "etc/felfw/machine.yaml"
    machine.write_text(machine.read_text().replace("theta1_offset_deg: 0.0", "theta1_offset_deg: 1.25"))
    proc = install(staged, wheel=wheel)  # no --loader/--implement: the installed ones stay
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (zdir / "credentials.txt").read_text() == before
    assert "theta1_offset_deg: 1.25" in machine.read_text()
    assert env_file(staged)["FELFW_LOADER"] == "RL-60" and env_file(staged)["FELFW_IMPLEMENT"] == "pallet-fork"


@pytest.mark.parametrize("args, message", [
    (["--loader", "RL-99"], "--loader RL-99: no deploy/loaders/RL-99.yaml (have: RL-60 RL-80"),
    (["--implement", "spoon"], "--implement spoon: no deploy/implements/spoon.yaml"),
    (["--machine-name", "Cab 17"], "--machine-name Cab 17: expected a lowercase key chunk"),
    (["--wheel", "/nonexistent/felfw.whl"], "no wheel"),
])
def test_bad_arguments_are_one_line_errors_before_anything_is_written(tmp_path, args, message):
    root = tmp_path / "root"
    proc = subprocess.run(["bash", str(INSTALL), "--root", str(root), *args], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (root / "opt").exists() and not (root / "etc").exists()
