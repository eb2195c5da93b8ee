"""The systemd units and the udev rule: systemd's own verifier where it exists, and the
settings the firmware's safety relies on, cross-checked against the cab machine layer."""

from __future__ import annotations

import configparser
import fnmatch
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from felfw.config import load_config
from tests.deploy.conftest import DEPLOY

UNITS = sorted((DEPLOY / "systemd").glob("felfw*"))


def unit(name: str) -> configparser.ConfigParser:
    """A unit file as sections of keys; repeated keys (ExecStart=, WantedBy=) keep the last."""
    parser = configparser.ConfigParser(strict=False, interpolation=None, delimiters=("=",))
    parser.optionxform = str
    parser.read(DEPLOY / "systemd" / name)
    return parser


def seconds(value: str) -> float:
    m = re.fullmatch(r"(\d+(?:\.\d+)?)(ms|s|min)?", value.strip())
    assert m, f"cannot read time span {value!r}"
    return float(m.group(1)) * {"ms": 1e-3, "s": 1.0, "min": 60.0, None: 1.0}[m.group(2)]


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed here")
def test_units_pass_systemd_analyze_verify(tmp_path):
    # The units name the cab computer's venv; point them at executables that exist here so
    # the verifier checks everything else (keys, values, dependencies) instead of stopping.
    felfw = shutil.which("felfw") or sys.executable
    for path in UNITS:
        text = path.read_text().replace("/opt/felfw/venv/bin/felfw", felfw)
        text = text.replace("/opt/felfw/venv/bin/python", sys.executable)
        (tmp_path / path.name).write_text(text)
    proc = subprocess.run(["systemd-analyze", "verify", *sorted(str(p) for p in tmp_path.iterdir())],
                          capture_output=True, text=True, timeout=120)
    # verify exits 0 on an unknown key and only warns: any output at all is a defect
    assert (proc.returncode, proc.stdout.strip(), proc.stderr.strip()) == (0, "", "")


def test_firmware_unit_restarts_on_failure_with_a_watchdog_the_loop_can_feed(monkeypatch):
    svc = unit("felfw-firmware.service")["Service"]
    assert svc["Type"] == "notify" and svc["NotifyAccess"] == "main"
    assert svc["Restart"] == "on-failure"
    watchdog_s = seconds(svc["WatchdogSec"])
    assert 0.2 <= watchdog_s <= 5  # long enough for a GC pause, short enough for a stuck loop
    # The cab layer's core.sd_notify must ping at least twice per WatchdogSec: the plugin
    # itself checks that against systemd's WATCHDOG_USEC at configure time.
    cfg = load_config(files=["cab-example"])
    (slot,) = [s for s in cfg.plugins.values() if s.type == "core.sd_notify"]
    pings_per_timeout = slot.rate_hz * watchdog_s
    assert pings_per_timeout >= 2, f"{pings_per_timeout} pings per WatchdogSec"
    assert cfg.scheduler.rate_hz % slot.rate_hz == 0
    # real time: the loop thread's CPU must be inside the unit's affinity, its FIFO priority
    # under the unit's RLIMIT_RTPRIO (else sched_setscheduler fails for a non-root user)
    affinity = {int(c) for c in svc["CPUAffinity"].split()}
    rt = cfg.scheduler.realtime
    assert set(rt.cpus) <= affinity
    assert rt.priority <= int(svc["LimitRTPRIO"])
    assert "CPUSchedulingPolicy" not in svc  # FIFO for the loop thread only, never for Zenoh's threads
    assert svc["User"] != "root" and svc["NoNewPrivileges"] == "yes"
    assert seconds(svc["TimeoutStopSec"]) >= 1  # time to send neutral valve commands


def test_firmware_starts_after_can0_and_the_router_it_talks_to():
    u = unit("felfw-firmware.service")["Unit"]
    assert "felfw-can0.service" in u["Requires"].split() and "felfw-can0.service" in u["After"].split()
    assert "felfw-router.service" in u["After"].split()
    text = (DEPLOY / "systemd" / "felfw-can0.service").read_text()
    assert re.search(r"^ExecStart=\S*ip link set can0 type can bitrate 250000\b", text, re.M)
    router = unit("felfw-router.service")["Service"]
    assert router["Type"] == "notify" and "deploy/router.py" in router["ExecStart"]
    assert "/etc/felfw/zenoh/router.json5" in router["ExecStart"]
    logger = unit("felfw-logger.service")["Service"]
    assert "--zenoh-config /etc/felfw/zenoh/logger.json5" in logger["ExecStart"]


# --- udev ------------------------------------------------------------------------------------

_TOKEN = re.compile(r'\s*([A-Z_]+)(?:\{([^}]+)\})?\s*(==|!=|\+=|:=|=)\s*"([^"]*)"\s*,?')
_KNOWN = {"ACTION", "SUBSYSTEM", "SUBSYSTEMS", "KERNEL", "ATTRS", "ATTR", "ENV", "SYMLINK", "GROUP", "MODE",
          "TAG", "RUN", "GOTO", "LABEL", "OWNER"}


def udev_rules(path: Path) -> list[list[tuple[str, str | None, str, str]]]:
    """The rules of a file as token lists; raises on anything udev would not parse."""
    text = re.sub(r"\\\n", " ", path.read_text())
    rules = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        tokens, pos = [], 0
        while pos < len(line):
            m = _TOKEN.match(line, pos)
            assert m, f"{path.name}:{n}: cannot parse at {line[pos:pos + 30]!r}"
            assert m.group(1) in _KNOWN, f"{path.name}:{n}: unknown key {m.group(1)}"
            tokens.append(m.groups())
            pos = m.end()
        rules.append(tokens)
    return rules


def udev_apply(rules, device: dict[str, str]) -> dict[str, list[str]]:
    """What the rules assign to a tty device with the given USB attributes (match keys only)."""
    out: dict[str, list[str]] = {}
    labels = {tok[3]: i for i, r in enumerate(rules) for tok in r if tok[0] == "LABEL"}
    i = 0
    while i < len(rules):
        rule, goto = rules[i], None
        matched = True
        for key, attr, op, value in rule:
            if op in ("==", "!="):
                actual = device.get(f"{key}{{{attr}}}" if attr else key, "")
                hit = fnmatch.fnmatchcase(actual, value)
                matched &= hit if op == "==" else not hit
        if matched:
            for key, attr, op, value in rule:
                if key == "GOTO":
                    goto = value
                elif op in ("=", "+=", ":=") and key != "LABEL":
                    out.setdefault(f"{key}{{{attr}}}" if attr else key, []).append(value)
        i = labels[goto] if goto else i + 1
    return out


@pytest.mark.parametrize("vendor, product, expect_imu", [
    ("2639", "0013", True),   # MTi-300 AHRS, native USB
    ("2639", "0017", True),   # MTi-G-700
    ("0403", "d38b", True),   # Xsens USB converter (FTDI, Xsens product id)
    ("0403", "6001", False),  # any other FTDI serial adapter: not the IMU
    ("1a86", "7523", False),  # CH340 adapter
])
def test_udev_rule_names_the_imu_and_nothing_else(vendor, product, expect_imu):
    rules = udev_rules(DEPLOY / "udev" / "70-felfw-imu.rules")
    got = udev_apply(rules, {"ACTION": "add", "SUBSYSTEM": "tty", "SUBSYSTEMS": "usb",
                             "ATTRS{idVendor}": vendor, "ATTRS{idProduct}": product})
    if expect_imu:
        assert got["SYMLINK"] == ["felfw-imu"] and got["GROUP"] == ["felfw"] and got["MODE"] == ["0660"]
    else:
        assert "SYMLINK" not in got and "GROUP" not in got
    # the firmware's IMU plugin reads exactly the symlink the rule makes
    cfg = load_config(files=["cab-example"])
    (imu,) = [s for s in cfg.plugins.values() if s.type == "imu.xsens"]
    assert imu.params["port"] == "/dev/felfw-imu"


def test_udev_rule_ignores_other_subsystems_and_removal():
    rules = udev_rules(DEPLOY / "udev" / "70-felfw-imu.rules")
    base = {"SUBSYSTEMS": "usb", "ATTRS{idVendor}": "2639", "ATTRS{idProduct}": "0013"}
    assert "SYMLINK" not in udev_apply(rules, {**base, "ACTION": "add", "SUBSYSTEM": "usb"})
    assert "SYMLINK" not in udev_apply(rules, {**base, "ACTION": "remove", "SUBSYSTEM": "tty"})
