"""The figures and the table of docs/identify.md, from both generators' data sets.

    python -m tests.identify.doc_figures docs/identify

writes residual-vs-signal.png (each simulator effect's residual against its signal, before and
after), errors.png (the test runs' worst payload error before and after, both generators) and
prints the results table (markdown).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from felfw.config import load_config  # noqa: E402
from felfw.dataset import read_dataset  # noqa: E402
from felfw.estimation.regressors import PayloadRegressors  # noqa: E402
from felfw.identify.figures import AFTER, BEFORE  # noqa: E402
from felfw.identify.library import by_family  # noqa: E402
from felfw.identify.pipeline import identify  # noqa: E402
from felfw.model import LoaderModel  # noqa: E402

from . import analytic  # noqa: E402
from .sim_sets import EFFECTS, MoveTimes, effect_dataset  # noqa: E402

ANALYTIC_MODELS = {"seal-friction": "friction-pressure_friction", "oil-temperature": "friction-temperature",
                   "pressure-offset": "friction-pressure_offset"}


def results() -> list[tuple[str, str, object]]:
    model = LoaderModel.from_config(load_config("RL-80", "bucket-200"))
    terms = PayloadRegressors(model)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        times = MoveTimes(Path(tmp))
        for name, eff in EFFECTS.items():
            out.append(("sim", name, identify(read_dataset(effect_dataset(Path(tmp) / name, name, times).root), terms, eff.model)))
    for name in analytic.EFFECTS:
        out.append(("analytic", name, identify(analytic.analytic_dataset(model, name), terms, ANALYTIC_MODELS.get(name, "friction"))))
    out.append(("analytic", "time-delay", identify(analytic.analytic_dataset(model, "time-delay"), terms, "friction-pressure_friction")))
    return out


def table(rows) -> str:
    lines = ["| generator | data set | declared | first (score) | added | residual RMS [N m] | max test error [% FS] | added parameters |",
             "|---|---|---|---|---|---|---|---|"]
    for gen, name, ident in rows:
        d = ident.as_dict()
        b, a, c = d["baseline"], d["after"], d["candidates"][0]
        extra = a["parameters"][len(ident.model.names):]
        ps = "; ".join(f"{p['name']} = {p['value']:.4g} ± {p['std']:.2g}" for p in extra)
        lines.append(f"| {gen} | {name} | `{b['model']}` | {c['family']} ({c['score']:.0f}) | {', '.join(d['selected']) or '-'} "
                     f"| {b['residual_rms_Nm']:.0f} -> {a['residual_rms_Nm']:.0f} | {b['max_error_fs_pct']:.3f} -> "
                     f"{a['max_error_fs_pct']:.3f} | {ps} |")
    return "\n".join(lines)


def figures(rows, out: Path) -> None:
    sims = [(n, i) for g, n, i in rows if g == "sim" and i.selected]
    cols = 2
    nrow = (len(sims) + cols - 1) // cols
    fig, axes = plt.subplots(nrow, cols, figsize=(10, 2.6 * nrow), squeeze=False)
    for (name, ident), ax in zip(sims, axes.ravel()):
        fam = ident.selected[0]
        cand = by_family(fam)
        x = np.concatenate([cand.signal.values(p.windowed(p.full), p, ident.model.terms) for p in ident.calibration])
        ax.plot(x, ident.before.residual, ".", color=BEFORE, markersize=2, label=f"before, RMS {ident.before.rms_Nm:.0f}")
        ax.plot(x, ident.after.residual, ".", color=AFTER, markersize=2, label=f"after, RMS {ident.after.rms_Nm:.0f}")
        ax.axhline(0.0, color="k", linewidth=0.5)
        ax.set_title(f"{name}: + {fam}", fontsize=8, loc="left")
        ax.set_xlabel(f"{cand.signal.name} [{cand.signal.unit}]", fontsize=7)
        ax.set_ylabel("residual [N m]", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6, markerscale=3)
    for ax in axes.ravel()[len(sims):]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(out / "residual-vs-signal.png", dpi=70)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(10, 3.8))
    before = [i.as_dict()["baseline"]["max_error_fs_pct"] for _, _, i in rows]
    after = [i.as_dict()["after"]["max_error_fs_pct"] for _, _, i in rows]
    idx = np.arange(len(rows))
    ax.bar(idx - 0.2, before, 0.4, color=BEFORE, label="before (declared model)")
    ax.bar(idx + 0.2, after, 0.4, color=AFTER, label="after (declared + added effects)")
    ax.axhline(1.0, color="tab:red", linestyle="--", linewidth=0.8, label="goal 1 % FS")
    ax.set_xticks(idx, [f"{g}: {n} ({i.spec.text})" for g, n, i in rows], rotation=60, fontsize=6, ha="right")
    ax.set_ylabel("max test-run error [% FS]")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "errors.png", dpi=80)
    plt.close(fig)


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/identify")
    out.mkdir(parents=True, exist_ok=True)
    rows = results()
    figures(rows, out)
    print(table(rows))
