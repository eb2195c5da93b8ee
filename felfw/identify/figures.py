"""The report's figures (matplotlib, Agg backend): built here, written by the caller.

- residual against time, before and after, every calibration run side by side;
- residual against the signal of each added effect (or of the top-ranked candidate when
  nothing was added), before and after, lifting and lowering apart;
- the ranking of the library (score = partial F of each candidate's ERR);
- the payload error of every run with a known truth, before and after, in % FS.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from felfw.identify.diagnostics import window_directions  # noqa: E402
from felfw.identify.library import Signal, by_family  # noqa: E402

BEFORE, AFTER = "tab:grey", "tab:blue"
GOAL_FS_PCT = 1.0


def _window_values(ident, signal: Signal) -> np.ndarray:
    return np.concatenate([np.asarray(signal.values(p.windowed(p.full), p, ident.model.terms), dtype=float) for p in ident.calibration])


def residual_time(ident):
    """Window residuals of the calibration runs against time, runs side by side."""
    t = _window_values(ident, Signal("t", "s"))
    run = ident.before.block.run
    fig, ax = plt.subplots(figsize=(11, 4))
    offset = 0.0
    for i, p in enumerate(ident.calibration):
        m = run == i
        x = t[m] - t[m].min() + offset
        ax.plot(x, ident.before.residual[m], ".", color=BEFORE, markersize=3, label="before" if i == 0 else None)
        ax.plot(x, ident.after.residual[m], ".", color=AFTER, markersize=3, label="after" if i == 0 else None)
        ax.text(offset, 1.0, p.file.removesuffix(".csv"), transform=ax.get_xaxis_transform(), fontsize=6, rotation=30, va="bottom")
        offset = x.max() + 2.0
        ax.axvline(offset - 1.0, color="k", linewidth=0.4, alpha=0.4)
    ax.axhline(0.0, color="k", linewidth=0.6)
    ax.set_xlabel("time in each calibration run's steady motion [s] (runs side by side)")
    ax.set_ylabel("torque residual [N m] (1 s means)")
    ax.set_title(f"before: {ident.spec.text} (RMS {ident.before.rms_Nm:.0f} N m)   after: {ident.after_model} "
                 f"(RMS {ident.after.rms_Nm:.0f} N m)", fontsize=9, loc="left", pad=28)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    return fig


def draw_residual_vs_signal(axes, ident, family: str, title: str = "") -> None:
    """On two axes: window residuals before and after against the signal the effect follows."""
    cand = by_family(family)
    x = _window_values(ident, cand.signal)  # in the display unit
    d = window_directions(ident.calibration)
    for ax, (label, res, colour) in zip(axes, (("before", ident.before.residual, BEFORE), ("after", ident.after.residual, AFTER))):
        for sgn, marker, name in ((1, "o", "lifting"), (-1, "v", "lowering")):
            m = d == sgn
            if m.any():
                ax.plot(x[m], res[m], marker, color=colour, markersize=3, alpha=0.7, linestyle="none", label=name)
        ax.axhline(0.0, color="k", linewidth=0.6)
        ax.set_xlabel(f"{cand.signal.name} [{cand.signal.unit}]")
        model = ident.spec.text if label == "before" else ident.after_model
        ax.set_title(f"{title}{label}: {model}, RMS {np.sqrt(np.mean(res ** 2)):.0f} N m", fontsize=8, loc="left")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("torque residual [N m]")


def residual_vs_signal(ident, family: str):
    """Window residuals before and after against the signal the effect follows."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    draw_residual_vs_signal(axes, ident, family)
    chosen = family in ident.selected
    fig.suptitle(f"{family} ({by_family(family).name}): {'added' if chosen else 'ranked first, not added'}", fontsize=10)
    return fig


def ranking(ident):
    """The first ranking of the library against the declared model."""
    rows = ident.selection.first_ranking
    fig, ax = plt.subplots(figsize=(8, 0.4 * max(3, len(rows)) + 1.2))
    names = [s.family for s in rows][::-1]
    scores = [max(s.score, 1e-2) for s in rows][::-1]
    colours = ["tab:green" if s.family in ident.selected else "tab:grey" for s in rows][::-1]
    ax.barh(names, scores, color=colours)
    ax.set_xscale("log")
    ax.set_xlabel("score: partial F of the ERR against the declared model (log); green = added")
    ax.set_title(f"candidate effects against {ident.spec.text}", fontsize=10, loc="left")
    ax.grid(True, axis="x", alpha=0.3)
    return fig


def payload_errors(ident):
    """Payload error per run with a known truth (test runs first), before and after."""
    fs = ident.full_scale_kg
    runs = [r for r in ident.runs if r.truth_kg is not None]
    runs.sort(key=lambda r: r.role != "test")
    fig, ax = plt.subplots(figsize=(max(6, 0.6 * len(runs) + 2), 4))
    idx = np.arange(len(runs))
    before = [r.error_fs_pct(r.before, fs) or 0.0 for r in runs]
    after = [r.error_fs_pct(r.after, fs) or 0.0 for r in runs]
    ax.bar(idx - 0.2, before, 0.4, color=BEFORE, label=f"before ({ident.spec.text})")
    ax.bar(idx + 0.2, after, 0.4, color=AFTER, label=f"after ({ident.after_model})")
    ax.axhline(GOAL_FS_PCT, color="tab:red", linestyle="--", linewidth=0.8, label="goal 1 % FS")
    ax.set_xticks(idx, [f"{r.file.removesuffix('.csv')}\n({r.role})" for r in runs], rotation=60, fontsize=7, ha="right")
    ax.set_ylabel(f"payload error [% FS] (FS {fs:g} kg)")
    ax.set_title("payload error before and after (calibration runs are in-sample)", fontsize=10, loc="left")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def report_figures(ident) -> dict[str, object]:
    """file name -> figure, for the report folder."""
    figs = {"residual-time.png": residual_time(ident)}
    shown = list(ident.selected) or [s.family for s in ident.selection.first_ranking[:1]]
    for fam in shown:
        figs[f"residual-vs-{fam}.png"] = residual_vs_signal(ident, fam)
    if ident.selection.first_ranking:
        figs["candidates.png"] = ranking(ident)
    if any(r.truth_kg is not None for r in ident.runs):
        figs["payload-errors.png"] = payload_errors(ident)
    return figs
