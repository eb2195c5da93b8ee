"""Plots show what was measured, in the units people read (deg, bar), and nothing invented."""

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from felfw import plots  # noqa: E402
from felfw.errors import UserError  # noqa: E402

T = np.arange(0, 5, 0.01)


def test_angles_are_drawn_in_degrees_and_invalid_samples_as_breaks():
    gamma = 0.1 * np.sin(T)
    valid = np.ones(T.size, bool)
    valid[100:120] = False
    fig, ax = plt.subplots()
    plots.plot_gamma(ax, plots.Trace(T, gamma, "rad", valid), plots.Trace(T, np.zeros_like(T), "rad"))
    y = ax.lines[0].get_ydata()
    assert np.allclose(y[valid], np.degrees(gamma[valid])) and np.all(np.isnan(y[~valid]))
    assert "deg" in ax.get_ylabel() and len(ax.lines) == 2
    plt.close(fig)


def test_pressures_in_bar_and_the_payload_band():
    fig, (a1, a2) = plt.subplots(2)
    plots.plot_pressures(a1, {"p1a": plots.Trace(T, np.full(T.size, 8.0e6), "Pa")})
    assert np.allclose(a1.lines[0].get_ydata(), 80.0) and "bar" in a1.get_ylabel()
    est = 600 + 40 * np.exp(-T)
    plots.plot_payload(a2, plots.Trace(T, est, "kg"), plots.Trace(T, np.full(T.size, 10.0), "kg"),
                       plots.Trace(T, np.full(T.size, 640.0), "kg"), full_scale_kg=1200)
    band = a2.collections[0].get_paths()[0].vertices[:, 1]
    assert band.min() == pytest.approx(est.min() - 20) and band.max() == pytest.approx(est.max() + 20)
    assert np.all(a2.lines[-1].get_ydata() == 640.0) and "FS 1200 kg" in a2.get_title(loc="left")
    plt.close(fig)


def test_the_demo_report_from_in_memory_traces(tmp_path):
    t = T
    trace = {
        "gamma": 0.05 * np.sin(t), "gamma_ref": np.zeros_like(t), "theta1": 1.2 + 0.3 * np.sin(0.5 * t),
        "theta1_dot": 0.15 * np.cos(0.5 * t), "p1a": 8e6 + 1e5 * np.sin(t), "p1b": np.full(t.size, 1.2e6),
        "p2a": np.full(t.size, 3e6), "p2b": np.full(t.size, 0.9e6), "payload_est_kg": 640 + 20 * np.exp(-t),
        "payload_std_kg": np.full(t.size, 8.0), "payload_kg": np.full(t.size, 640.0),
    }
    traces = plots.traces_from_arrays(t, trace)
    assert traces["gamma"].unit == "rad" and traces["p1a"].unit == "Pa"
    faults = [{"code": "sensor.stale", "plugin": "imu", "t": 2.0, "active": True},
              {"code": "sensor.stale", "plugin": "imu", "t": 2.5, "active": False}]
    out = plots.demo_report(traces, faults, tmp_path / "report.png", title="RL-80 / bucket-200")
    img = mpimg.imread(out)
    assert img.shape[1] == 1200  # 10 in at 120 dpi
    assert img.shape[0] > 5 * 200  # five panels: gamma, boom, pressures, payload, faults
    with pytest.raises(UserError, match="write the plot as .png"):
        plots.demo_report(traces, [], tmp_path / "report.jpg")


def test_signals_sharing_a_unit_share_a_panel(tmp_path):
    traces = {"theta1": plots.Trace(T, np.full(T.size, math.pi / 2), "rad"),
              "theta2": plots.Trace(T, np.zeros(T.size), "rad"),
              "p1a": plots.Trace(T, np.full(T.size, 1e6), "Pa")}
    out = plots.plot_signals(traces, tmp_path / "s.png")
    h2 = mpimg.imread(out).shape[0]
    one = plots.plot_signals({"p1a": traces["p1a"]}, tmp_path / "one.png")
    assert h2 > 1.5 * mpimg.imread(one).shape[0]  # two panels (rad, Pa), not three
    with pytest.raises(UserError, match="nothing to plot"):
        plots.plot_signals({}, tmp_path / "e.png")
