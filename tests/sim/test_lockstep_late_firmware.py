"""Lockstep survives a firmware that subscribes after some other tool (a logger on fel/**)."""

import json
import subprocess
import sys
import time

import yaml

from felfw.bus.session import make_config, open_session
from tests.core.conftest import free_port


def test_plant_tick_zero_reaches_a_firmware_that_comes_late(tmp_path):
    port = free_port()
    plant = subprocess.Popen([sys.executable, "-m", "felfw.cli.main", "sim", "--scenario", "lower-medium", "--lockstep",
                              "--duration", "2", "--listen", f"tcp/127.0.0.1:{port}", "--json"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    logger = None
    try:
        time.sleep(1.0)
        # the first subscriber to match is not the firmware: the plant's first tick goes to it alone
        logger = open_session(make_config("peer", [], [f"tcp/127.0.0.1:{port}"]))
        sub = logger.declare_subscriber("fel/**", lambda s: None)
        time.sleep(1.0)
        layer = tmp_path / "fw.yaml"
        layer.write_text(yaml.safe_dump({"bus": {"connect": [f"tcp/127.0.0.1:{port}"], "listen": []}}))
        fw = subprocess.run([sys.executable, "-m", "felfw.cli.main", "run", "-c", "sim-remote", "-c", str(layer),
                             "--duration", "2", "--json"], capture_output=True, text=True, timeout=120)
        sub.undeclare()
        assert fw.returncode == 0, fw.stderr
        report = json.loads(fw.stdout)
        assert report["clock"] == "stepped" and report["ticks"] == 200
        assert not [f for f in report["faults"] if f["code"] == "sim.remote.lost"], report["faults"]
        out, err = plant.communicate(timeout=60)
        assert plant.returncode == 0, err
        assert json.loads(out)["ticks"] == 200
    finally:
        if logger is not None:
            logger.close()
        if plant.poll() is None:
            plant.kill()
