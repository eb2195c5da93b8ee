"""The ESL plugins in the scheduler with the simulated loader: driver override, frames,
faults, the lift/lower schedule, the differentiator plugins."""

import math

import numpy as np
import pytest
import yaml

from .simloop import error_deg, run

LIFT_THEN_LOWER = {
    "description": "lift, hold, lower with ESL engaged (the schedule switches PI -> proposed)",
    "duration_s": 20, "initial": {"theta1_deg": 60, "gamma_deg": 0}, "payload": "half", "rpm": 2000,
    "driver": {"esl_enable": {"steps": [[0, 0], [0.5, 1]]},
               "joy_boom": {"points": [[0, 0], [1, 0], [1.5, 0.65], [7, 0.65], [7.5, 0], [10, 0], [10.5, -0.65],
                                       [17, -0.65], [17.5, 0]]},
               "joy_tool": 0},
}


def scenario_file(tmp_path, spec, name="s.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(spec))
    return str(path)


def test_driver_tilt_joystick_overrides_and_moves_the_reference(tmp_path):
    spec = yaml.safe_load(open("sim/scenarios/lower-medium.yaml"))
    spec["driver"]["joy_tool"] = {"steps": [[0, 0], [5.0, 0.6], [6.0, 0]]}
    r, _ = run(scenario_file(tmp_path, spec), "proposed", "empty")
    t, tr = r.t, r.trace
    held = (t > 5.05) & (t < 5.95)
    assert np.all(tr["u2"][held] == pytest.approx(0.6))  # the driver's command, untouched
    ref_before, ref_after = tr["gamma_ref"][t < 4.9][-1], tr["gamma_ref"][t > 6.5][0]
    assert math.degrees(ref_after - ref_before) > 2.0  # 1 s of tilt-in moved the reference up
    assert np.abs(error_deg(r, 7.0, 13.0)).max() < 0.3  # and ESL holds the new angle


@pytest.mark.parametrize("frame", ["world", "tractor"])
def test_frame_world_uses_the_imu_pitch(frame):
    # slope: the tractor pitches 8 deg nose-up while the boom lifts
    r, _ = run("slope", "proposed", plugins={"gamma": {"type": "esl.gamma", "params": {"frame": frame}}})
    t, tr = r.t, r.trace
    world = np.degrees(tr["gamma_true"])  # the simulator's true world angle
    change = world[t > 12].mean() - world[(t > 1) & (t < 2.5)].mean()
    if frame == "world":
        assert abs(change) < 0.5
    else:  # held in the tractor frame, the implement tips with the tractor
        assert change == pytest.approx(8.0, abs=0.7)


def test_stale_angle_sensor_faults_to_neutral_until_re_engaged():
    # fault-theta2-dropout: the tool angle sensor sends nothing for 0.5 s from 5 s
    r, _ = run("fault-theta2-dropout", "proposed")
    codes = [(f["code"], f["plugin"]) for f in r.faults]
    assert ("esl.input", "esl") in codes
    fault_t = min(f["tick"] for f in r.faults if f["code"] == "esl.input") / 100.0
    assert 5.0 < fault_t <= 5.0 + 0.05 + 0.02  # within the 50 ms stale timeout
    after = r.t >= fault_t
    assert np.all(r.trace["u2"][after] == 0.0)  # neutral, and ESL stays off though the sensor came back


def test_schedule_switches_pi_for_lifting_proposed_for_lowering(tmp_path):
    r, m = run(scenario_file(tmp_path, LIFT_THEN_LOWER), "scheduled", "half")
    rep = r.report["esl"]
    # law changes: proposed -> pi when lifting starts, pi -> proposed when it stops; standstill and
    # lowering share the proposed law. More would be mode chatter at the thresholds.
    assert rep["mode_switches"] == 2
    assert rep["steady_error_deg"]["lifting"] <= 0.5 and rep["steady_error_deg"]["lowering"] <= 0.5
    assert m["peak_error_deg"] <= 2.0


def test_differentiator_plugins_estimate_the_boom_rate():
    extra = {"d_hgo": {"type": "diff.hgo", "params": {"signals": ["theta1", "x1"], "k1": 20.0}},
             "d_std": {"type": "diff.std", "params": {"signals": ["theta2"], "lipschitz": 2.0}}}
    from felfw.runtime import run_stepped
    from felfw.cli.esl import controller_plugins
    from sim.runs import sim_config

    cfg = sim_config("RL-80", "bucket-200", "lift-medium", controllers={**controller_plugins("proposed"), **extra})
    r = run_stepped(cfg, 12.0, record=("theta1_dot", "theta1_dot_true", "x1_dot", "theta2_dot", "theta2_dot_true"))
    steady = (r.t > 3) & (r.t < 9)
    err = r.trace["theta1_dot"][steady] - r.trace["theta1_dot_true"][steady]
    assert math.degrees(np.sqrt(np.mean(err**2))) < 0.3  # deg/s, against ~2.5 deg/s of lifting
    assert np.all(r.trace["x1_dot"][steady] > 0)  # lifting extends the lift cylinder (m/s)
    # the super-twisting differentiator amplifies the 0.03 deg sensor noise more (thesis 6.2,
    # tests/esl/test_differentiators.py: ~0.02 rad/s at L = 2)
    err2 = r.trace["theta2_dot"][steady] - r.trace["theta2_dot_true"][steady]
    assert math.degrees(np.sqrt(np.mean(err2**2))) < 1.5


def test_bad_params_are_one_line_config_errors():
    from felfw.errors import ConfigError
    from felfw.cli.esl import controller_plugins
    from sim.runs import sim_config

    with pytest.raises(ConfigError, match="controller"):
        sim_config("RL-80", "bucket-200", "lift-slow", controllers=controller_plugins("lqr"))
    from felfw.runtime import run_stepped

    cfg = sim_config("RL-80", "bucket-200", "lift-slow",
                     controllers={"d": {"type": "diff.hgo", "params": {"signals": ["oil_level"]}}})
    with pytest.raises(ConfigError, match="unit"):
        run_stepped(cfg, 0.1)
