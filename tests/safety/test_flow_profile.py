"""The time-optimal lift velocity for a pump flow with ESL (thesis Fig. 4.3) and its command
`felfw esl flow-profile`."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from felfw.cli.esl_flow import profile_report
from felfw.config import load_config
from felfw.model import LoaderModel
from felfw.safety.flow_profile import LPM, time_optimal_lift

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def rl80():
    return LoaderModel.from_config(load_config("RL-80", "bucket-200"))


def test_the_flows_add_up_to_the_pump_and_split_by_r_ref(rl80):
    prof = time_optimal_lift(rl80, 20 * LPM, lift_flow_max=40 * LPM, dead_zone=(-0.27, 0.22), gamma=30 * DEG)
    assert not prof.valve_limited.any()
    np.testing.assert_allclose(prof.lift_flow + prof.tilt_flow, 20 * LPM, rtol=1e-12)
    np.testing.assert_allclose(prof.tilt_flow / prof.lift_flow, prof.r_ref, rtol=1e-12)  # eq. 4.4
    np.testing.assert_allclose(prof.lift_flow, rl80.lift.area_b * np.abs(prof.velocity), rtol=1e-12)  # rod side fills
    # the tool angle keeps gamma: theta1 + theta2 - 90 deg = 30 deg (3.14)
    np.testing.assert_allclose(prof.theta1 + prof.theta2 - 90 * DEG, 30 * DEG, atol=1e-12)
    # and the tilt's velocity is what dtheta2 = -dtheta1 (4.1) asks for through h2
    tilt_velocity = np.abs(rl80.tilt.lever(prof.theta2)) * np.abs(prof.theta1_dot)
    np.testing.assert_allclose(prof.tilt_flow, rl80.tilt.area_a * tilt_velocity, rtol=1e-9)


def test_the_optimal_velocity_is_not_constant_and_beats_the_constant_one(rl80):
    prof = time_optimal_lift(rl80, 20 * LPM, lift_flow_max=40 * LPM, dead_zone=(-0.27, 0.22), gamma=30 * DEG)
    speed = np.abs(prof.velocity)
    assert speed.max() / speed.min() > 1.2  # the geometry makes it vary along the stroke (Fig. 4.3)
    assert prof.travel_time < 0.95 * prof.constant_time
    # the travel time, integrated independently in time along x1(t) with the profile's velocity
    x_desc = prof.x1  # lowering: x1 falls
    v_of_x = lambda x: np.interp(x, x_desc[::-1], prof.velocity[::-1])
    hit = lambda t, y: y[0] - x_desc[-1]
    hit.terminal = True
    sol = solve_ivp(lambda t, y: [v_of_x(y[0])], (0, 100), [x_desc[0]], events=hit, max_step=0.05, rtol=1e-8)
    assert sol.t_events[0][0] == pytest.approx(prof.travel_time, rel=0.005)


def test_lifting_fills_the_piston_sides_and_a_large_flow_is_capped_by_the_lift_section(rl80):
    up = time_optimal_lift(rl80, 20 * LPM, lift_flow_max=28 * LPM, dead_zone=(-0.27, 0.22), direction="lifting")
    assert np.all(up.velocity > 0)
    np.testing.assert_allclose(up.lift_flow, rl80.lift.area_a * up.velocity, rtol=1e-12)
    big = time_optimal_lift(rl80, 100 * LPM, lift_flow_max=40 * LPM, dead_zone=(-0.27, 0.22))
    assert big.valve_limited.all() and np.allclose(big.command, -1.0) and np.allclose(big.lift_flow, 40 * LPM)
    # 20 L/min at gamma 0: the compensated lowering command lies past the dead zone, short of full
    low = time_optimal_lift(rl80, 20 * LPM, lift_flow_max=40 * LPM, dead_zone=(-0.27, 0.22))
    assert np.all((low.command < -0.27) & (low.command > -0.7))
    with pytest.raises(ValueError, match="tool range"):
        time_optimal_lift(rl80, 20 * LPM, lift_flow_max=40 * LPM, dead_zone=(-0.27, 0.22), gamma=150 * DEG)


def test_the_report_uses_the_machine_config():
    out, _ = profile_report("RL-60", "pallet-fork", 20.0, 0.0, "lowering")
    assert out["loader"] == "RL-60" and len(out["points"]) == 25
    assert out["lift_section_max_lpm"] == pytest.approx(5.6e-7 * math.sqrt(14e5) / LPM, rel=1e-3)
    assert out["pump_rpm_equivalent"] == pytest.approx(20e3 / 28.6, rel=1e-3)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "felfw.cli.main", "esl", "flow-profile", *args],
                          capture_output=True, text=True, timeout=60, check=False)


def test_cli_json_plot_and_one_line_errors(tmp_path):
    png = tmp_path / "profile.png"
    r = _cli("--loader", "RL-80", "--implement", "bucket-200", "--flow-lpm", "20", "--plot", str(png), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert {"travel_time_s", "constant_velocity_time_s", "points", "plot"} <= set(out)
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    bad = _cli("--flow-lpm", "0")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--flow-lpm" in bad.stderr
    bad = _cli("--flow-lpm", "20", "--gamma-deg", "150")
    assert bad.returncode == 2 and "tool range" in bad.stderr and "Traceback" not in bad.stderr
