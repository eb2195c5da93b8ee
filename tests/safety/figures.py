"""The figures and tables of docs/safety.md: `python -m tests.safety.figures OUT_DIR`.

Flow limitation on the simulator with the standard firmware, with and without the mitigation,
over seeds; the rpm step; the time-optimal profile of `felfw esl flow-profile`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from felfw.cli.esl_flow import plot_profile, profile_report

from .helpers import firmware, run_recorded

CASES = [("RL-80", "bucket-200", "lower-low-rpm", "full"), ("RL-80", "bucket-200", "lower-low-rpm", "empty"),
         ("RL-80", "bucket-200", "rpm-step", "empty"), ("RL-80", "bucket-200", "rpm-step", "full"),
         ("RL-80", "bucket-200", "lower-fast", "full"), ("RL-60", "pallet-fork", "lower-low-rpm", "full"),
         ("RL-60", "pallet-fork", "lower-fast", "empty")]
RECORD = ["u1", "joy_boom", "gamma_true", "gamma_ref", "u2", "rpm", "r_difference", "theta1_true"]


def release_s(rec) -> float | None:
    """From the firmware's first 2000 rpm sample to the last tick the lever was held back (until 12 s)."""
    t, rpm = rec.t, rec["rpm"]
    hi = np.flatnonzero(rpm >= 2000.0)
    if not hi.size:
        return None
    seen = t[hi[0]]
    limited = np.abs(rec["u1"]) < np.abs(rec["joy_boom"]) - 1e-9
    m = (t >= seen) & (t < 12.0) & limited
    return round(float(t[m].max() + 0.01 - seen), 2) if m.any() else 0.0


def acceptance(seeds=range(4)) -> list[str]:
    rows = ["| loader | scenario | payload | steady ESL error off [deg] | on [deg] (seeds 0-3) | saturation level | "
            "release after the rpm step [s] |", "|---|---|---|---|---|---|---|"]
    for lo, im, sc, pl in CASES:
        off = run_recorded(firmware(sc, payload=pl, loader=lo, implement=im, flow={"mitigation": False}), 14.0, RECORD)
        on = [run_recorded(firmware(sc, payload=pl, seed=s, loader=lo, implement=im), 14.0, RECORD) for s in seeds]
        err = [r.result.report["esl"]["steady_error_deg"]["lowering"] for r in on]
        sat = [r.result.report["flow_limit"]["saturation_level"] for r in on]
        rel = [release_s(r) for r in on] if sc == "rpm-step" else None
        rows.append(f"| {lo} | {sc} | {pl} | {off.result.report['esl']['steady_error_deg']['lowering']:.2f} | "
                    f"{min(err):.2f}-{max(err):.2f} | {min(sat):.3f}..{max(sat):.3f} | "
                    f"{'-' if rel is None else f'{min(rel):.2f}-{max(rel):.2f}'} |")
    return rows


def traces_figure(out: Path, scenario: str, payload: str, title: str) -> Path:
    from felfw.plots import _save, plt

    runs = {m: run_recorded(firmware(scenario, payload=payload, flow={"mitigation": m}), 12.0, RECORD) for m in (False, True)}
    fig, axes = plt.subplots(3, 1, figsize=(8.0, 7.5), sharex=True)
    for m, rec in runs.items():
        err = np.degrees(rec["gamma_true"] - rec["gamma_ref"])
        label = "mitigation" if m else f"no mitigation (to {np.nanmin(err[rec.valid['gamma_ref']]):.0f} deg)"
        err[~rec.valid["gamma_ref"]] = np.nan
        axes[0].plot(rec.t, err, label=label)
        axes[1].plot(rec.t, rec["u1"], label=f"u1, {label}")
        axes[2].plot(rec.t, np.degrees(rec["theta1_true"]), label=label)
    axes[1].plot(runs[True].t, runs[True]["joy_boom"], "k--", lw=0.8, label="driver's lever")
    axes[0].set_ylim(-6, 3)
    axes[0].set_ylabel("ESL error [deg]")
    axes[1].set_ylabel("boom command")
    axes[2].set_ylabel("theta1 [deg]")
    axes[2].set_xlabel("t [s]")
    if scenario == "rpm-step":
        for ax in axes:
            ax.axvline(6.0, color="tab:red", lw=0.8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(title, fontsize=11)
    return _save(fig, out)


def main(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    traces_figure(folder / "flow-limit-RL-80-lower-low-rpm-full.png", "lower-low-rpm", "full",
                  "RL-80 + bucket-200, 800 rpm, full bucket, lever -1 from 1.5 s")
    traces_figure(folder / "flow-limit-RL-80-rpm-step-empty.png", "rpm-step", "empty",
                  "RL-80 + bucket-200, 800 -> 2000 rpm at 6 s, lever -0.8")
    for gamma in (0.0, 30.0):
        out, prof = profile_report("RL-80", "bucket-200", 20.0, gamma, "lowering")
        plot_profile(prof, out, folder / f"flow-profile-RL-80-20lpm-gamma{gamma:g}.png")
        print(f"profile gamma {gamma:g}: {out['lift_velocity_m_s']} m/s, travel {out['travel_time_s']} s vs "
              f"{out['constant_velocity_time_s']} s constant ({out['time_saved_pct']} % saved), u1 "
              f"{out['points'][0]['u1']}..{out['points'][-1]['u1']}")
    print("\n".join(acceptance()))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("docs/safety"))
