"""Nested, run-grouped cross-validation of the choice, and the deployment gate.

Every test of the selection (felfw.identify.selection: HAC F-test, grouped cross-validation,
placebo, bounds, the backward step) is made on the runs the structure is chosen on, so a
held-out check of the chosen structure's fit (felfw.identify.floor.held_out) validates the fit,
not the choice: with a dictionary of 324 terms something passes on almost any data (fleet
RL-60 machine 8: two dictionary terms passed every test and made the test lifts worse, offline
2.93 -> 5.60 % FS). Here the whole choice is repeated without each calibration run in turn:

  for each calibration run g: select (library, discovery, backward step, bounds) on the other
  runs, as identify does on all of them (felfw.identify.pipeline.select), then predict run g
  with the model so chosen, fitted to the other runs, and with the declared baseline fitted
  to the same runs:

    torque   e_g = y_g - m_g r_g - A_g b           (N m per window, the residual's energy)
    weighing m_g^ = r~_g . y~_g / r~_g . r~_g      (kg: run g weighed blind, as a test run is,
             y~ = y - Z b, r~ = r + W b; felfw.identify.selection.weighing_cv)

An effect e of the selection on all runs is deployed only when the choice that found it holds
on runs it did not see, judged per fold as the selection's own grouped cross-validation judges
(a run the others extrapolate to, such as the only slow full lowering, must not decide alone:
on fleet RL-60 machine 4 one such fold made the pooled held-out energy with a p1a gain 14x the
energy without it, while 9 of 12 folds improved):

  chosen     the selection without run g chose e in more than half of the folds;
  torque     with e (each fold's choice, e added where that fold did not choose it) against
             without it (taken out where it did), the relative reduction of run g's held-out
             energy beyond the floor's noise share of e's extra parameters, sigma^2
             (|P_with|_F^2 - |P_without|_F^2) with P the map from the other runs' targets to run
             g's prediction (its noise enters the held-out error that much more because e was
             fitted), is positive on the median fold and on more than half of the folds;
  weighing   at least half of the held-out runs weigh (blind) no worse with e (the model
             weighs; a term that fits torque and weighs worse is not one);

and the set of the effects so passing, fitted without each run, must beat the baseline on those
runs by the same two rules: what the firmware weighs with weighs most held-out calibration runs
no worse than its own model does.
Nothing passing: the deployed model is the baseline, the firmware's own model, and the JSON
says why (the verdict is the deployed model's). The choice procedure as a whole (each fold's
own choice against the declared model on the run it did not see: the nested held-out error) is
reported (`overall`, `choice_holds`, and a note when it does not beat the baseline) but does not
gate: a fold that extrapolates (the only empty lowering held out) may choose something else that
mispredicts its run badly (second generator, port loss at 100 Hz: 6 of 8 folds chose the loss
term, two a payload COG that mispredicted their run 3-50x, so the procedure's held-out energy is
2.8x the baseline's), while with the term found on all runs the held-out energy falls 10x
against without it in every fold's choice: the gate is the effect's.
Only calibration runs enter: the test lifts are never looked at.

Cost: the selection once per calibration run (N times identify's); the per-run rows are built
once and reused (felfw.identify.design.build's per-run memo), the fits per fold are the
regularised least squares of the fold's design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from felfw.estimation.quasi_static import CALIBRATION_RIDGE, unit_rms
from felfw.identify.declared import DeclaredModel, RunPart
from felfw.identify.design import Fit, build, fit
from felfw.identify.library import Candidate, Correction
from felfw.identify.floor import NoiseFloor


def label(c: Candidate) -> str:
    return c.name if c.family == "discovered" else c.family


@dataclass
class Prediction:
    """One model's prediction of a held-out calibration run."""

    sse: float  # N m^2: the held-out torque residual's energy
    spread: float  # |P|_F^2: how much of the other runs' noise the prediction carries
    weighing_err_kg: float  # blind weighing of the run against its known payload
    rows: int


def predict(model: DeclaredModel, train: Fit, part: RunPart) -> Prediction:
    """Run part predicted by train (a fit to other runs): its rows at train's converged
    corrections, the declared parameters and the column effects' coefficients (a correction's
    last increment vanishes at convergence: its columns take no coefficient)."""
    blk = build(model, [part], train.corrections, train.effects, train.theta)
    cols = [blk.X] + [blk.effect(c.key) for c in train.effects]
    b = np.concatenate([train.theta] + [np.zeros(c.k) if isinstance(c, Correction) else np.asarray(train.beta[c.key], float)
                                         for c in train.effects])
    A = np.column_stack(cols)
    e = blk.target - A @ b
    # |P|_F^2 for the regularised least squares of design.scaled_lstsq on train's rows
    As, scale = unit_rms(train.design())
    n, k = As.shape
    M = np.linalg.inv(As.T @ As + CALIBRATION_RIDGE * n * np.eye(k))
    At = A / scale
    spread = float(np.sum((At @ M @ As.T) ** 2))
    Z = np.column_stack([blk.X] + [blk.cols[c.key][0] for c in train.effects])
    W = np.column_stack([np.zeros_like(blk.X)] + [blk.cols[c.key][1] for c in train.effects])
    y = blk.y - Z @ b
    r = blk.r + W @ b
    m_hat = float(r @ y) / float(r @ r)
    return Prediction(float(e @ e), spread, m_hat - float(part.payload_kg), len(e))


@dataclass
class Fold:
    run: str  # the held-out calibration run's file
    chosen: list[str]  # labels the selection on the other runs chose
    baseline: Prediction
    selected: Prediction
    with_effect: dict[str, Prediction] = field(default_factory=dict)  # label -> the fold's choice with it
    without_effect: dict[str, Prediction] = field(default_factory=dict)  # label -> without it

    def as_dict(self) -> dict:
        return {"run": self.run, "chosen": list(self.chosen), "baseline_sse_Nm2": _g(self.baseline.sse),
                "selected_sse_Nm2": _g(self.selected.sse), "baseline_weighing_error_kg": _g(self.baseline.weighing_err_kg),
                "selected_weighing_error_kg": _g(self.selected.weighing_err_kg)}


def _g(x: float) -> float | None:
    return None if not math.isfinite(x) else float(f"{x:.4g}")


@dataclass
class Figures:
    """Pooled over the folds: held-out energy, the noise share's spread, weighing error."""

    sse: float
    spread: float
    weighing_sq_kg2: float

    @classmethod
    def of(cls, preds: list[Prediction]) -> "Figures":
        return cls(sum(p.sse for p in preds), sum(p.spread for p in preds), sum(p.weighing_err_kg**2 for p in preds))


@dataclass
class Comparison:
    """Two models' held-out predictions over the same folds, judged per fold as the selection's
    own grouped cross-validation is (felfw.identify.selection.grouped_cv): a run the baseline
    extrapolates to badly (the only slow full lowering held out) must not decide alone, in
    either direction, so the median over the folds decides and the pooled sums are reported."""

    torque_median: float  # median over folds of the relative reduction of the held-out energy, noise share included
    torque_folds: int  # folds where it is lower
    weighing_folds: int  # folds whose blind weighing is no worse
    share_Nm2: float  # the floor's noise share of the extra parameters, pooled
    folds: int

    @classmethod
    def of(cls, with_: list[Prediction], without: list[Prediction], sigma_Nm: float) -> "Comparison":
        share = [sigma_Nm**2 * max(a.spread - b.spread, 0.0) for a, b in zip(with_, without)]
        red = [1.0 - (a.sse + s) / b.sse if b.sse > 0 else 0.0 for a, b, s in zip(with_, without, share)]
        weigh = [abs(a.weighing_err_kg) <= abs(b.weighing_err_kg) for a, b in zip(with_, without)]
        return cls(float(np.median(red)), int(sum(r > 0 for r in red)), int(sum(weigh)), float(sum(share)), len(red))

    @property
    def torque_better(self) -> bool:
        """The held-out torque error is lower beyond the noise share on the median fold and on most folds."""
        return self.torque_median > 0.0 and 2 * self.torque_folds > self.folds

    @property
    def weighing_not_worse(self) -> bool:
        """At least half of the held-out runs weigh no worse."""
        return 2 * self.weighing_folds >= self.folds

    def as_dict(self, prefix: str = "") -> dict:
        return {f"{prefix}torque_median_reduction": _g(self.torque_median), f"{prefix}folds_torque_better": self.torque_folds,
                f"{prefix}folds_weighing_not_worse": self.weighing_folds, f"{prefix}noise_share_Nm2": _g(self.share_Nm2),
                f"{prefix}torque_better": self.torque_better, f"{prefix}weighing_not_worse": self.weighing_not_worse}


@dataclass
class NestedCheck:
    folds: list[Fold]
    found: list[Candidate]  # the selection on all runs (beyond the forced effects)
    floor: NoiseFloor
    effects: list[dict] = field(default_factory=list)  # per found effect: the gate's figures
    deployed: list[Candidate] = field(default_factory=list)
    overall: dict = field(default_factory=dict)
    why: str = ""

    @property
    def choice_holds(self) -> bool:
        """Whether each fold's own choice beats the baseline on the run it did not see, on both
        figures: what a verdict "explained" also needs."""
        return bool(self.overall.get("torque_better")) and bool(self.overall.get("weighing_not_worse"))

    def as_dict(self) -> dict:
        return {"folds": len(self.folds), "found": [label(c) for c in self.found], "deployed": bool(self.deployed),
                "deployed_effects": [label(c) for c in self.deployed], "why": self.why, "choice_holds": self.choice_holds,
                "overall": self.overall,
                "effects": self.effects, "per_fold": [f.as_dict() for f in self.folds]}


def nested_check(model: DeclaredModel, cal: list[RunPart], found: Fit, forced: int, floor: NoiseFloor, select, lags: int) -> NestedCheck:
    """The gate (module docstring). select(parts) -> Selection is the whole choice on parts
    (felfw.identify.pipeline.select with the floor of all runs, so each fold's discovery stops
    where the data's noise is, not where a fold's estimate of it is)."""
    effects = found.effects[forced:]
    sigma = floor.sigma_Nm
    folds: list[Fold] = []
    for g, part in enumerate(cal):
        rest = [p for i, p in enumerate(cal) if i != g]
        sel = select(rest)
        mine = sel.final.effects
        chosen = [label(c) for c in mine[forced:]]
        fold = Fold(part.file, chosen, predict(model, sel.baseline, part), predict(model, sel.final, part))
        for c in effects:
            name = label(c)
            if name in chosen:
                fold.with_effect[name] = fold.selected
                without = [e for e in mine if label(e) != name]
                fold.without_effect[name] = predict(model, fit(model, rest, without, lags), part) if len(without) > forced else fold.baseline
            else:
                fold.without_effect[name] = fold.selected
                fold.with_effect[name] = predict(model, fit(model, rest, mine + [c], lags), part)
        folds.append(fold)
    check = NestedCheck(folds, list(effects), floor)
    n = len(folds)
    base, chosen_fig = Figures.of([f.baseline for f in folds]), Figures.of([f.selected for f in folds])
    proc = Comparison.of([f.selected for f in folds], [f.baseline for f in folds], sigma)
    check.overall = {"held_out_sse_baseline_Nm2": _g(base.sse), "held_out_sse_selected_Nm2": _g(chosen_fig.sse),
                     "held_out_rms_baseline_Nm": _g(math.sqrt(base.sse / _rows(folds))),
                     "held_out_rms_selected_Nm": _g(math.sqrt(chosen_fig.sse / _rows(folds))),
                     "weighing_rms_baseline_kg": _g(math.sqrt(base.weighing_sq_kg2 / n)),
                     "weighing_rms_selected_kg": _g(math.sqrt(chosen_fig.weighing_sq_kg2 / n)), **proc.as_dict()}
    keep = []
    for c in effects:
        name = label(c)
        times = sum(name in f.chosen for f in folds)
        pw, pwo = [f.with_effect[name] for f in folds], [f.without_effect[name] for f in folds]
        w, wo = Figures.of(pw), Figures.of(pwo)
        cmp = Comparison.of(pw, pwo, sigma)
        t_ok, w_ok = cmp.torque_better, cmp.weighing_not_worse
        majority = 2 * times > n
        ok = majority and t_ok and w_ok
        why = ("passes" if ok else "; ".join(x for x, bad in (
            (f"chosen in {times} of {n} folds", not majority),
            ("the held-out torque error is not lower with it by more than the noise share", not t_ok),
            ("the held-out runs weigh worse with it", not w_ok)) if bad))
        check.effects.append({"effect": name, "family": c.family, "folds_chosen": times, "folds": n,
                              "held_out_sse_with_Nm2": _g(w.sse), "held_out_sse_without_Nm2": _g(wo.sse), **cmp.as_dict(),
                              "weighing_rms_with_kg": _g(math.sqrt(w.weighing_sq_kg2 / n)),
                              "weighing_rms_without_kg": _g(math.sqrt(wo.weighing_sq_kg2 / n)),
                              "deployed": ok, "why": why})
        if ok:
            keep.append(c)
    if keep:
        # the set that would be deployed, as a whole, against the baseline on each run it was not
        # fitted to: what the firmware weighs with must not weigh worse than its own model
        names = sorted(label(c) for c in keep)
        preds = [f.selected if sorted(f.chosen) == names else
                 predict(model, fit(model, [p for i, p in enumerate(cal) if i != g], found.effects[:forced] + keep, lags), cal[g])
                 for g, f in enumerate(folds)]
        dep = Figures.of(preds)
        dc = Comparison.of(preds, [f.baseline for f in folds], sigma)
        d_torque, d_weigh = dc.torque_better, dc.weighing_not_worse
        check.overall.update({"deployed_set": [label(c) for c in keep], "held_out_sse_deployed_set_Nm2": _g(dep.sse),
                              "weighing_rms_deployed_set_kg": _g(math.sqrt(dep.weighing_sq_kg2 / n)), **dc.as_dict("deployed_set_")})
        if not (d_torque and d_weigh):
            for e in check.effects:
                if e["deployed"]:
                    e["deployed"] = False
                    e["why"] = "passes alone, but the set it would be deployed in does not beat the baseline held out"
            check.why = ("the effects that pass alone (" + ", ".join(names) + "), fitted without each calibration run, do not beat "
                         "the baseline on it: " + "; ".join(x for x, bad in (
                             ("held-out torque error not lower by more than the noise share", not d_torque),
                             ("held-out runs weigh worse", not d_weigh)) if bad))
            keep = []
    if not effects:
        check.why = "nothing was found on all calibration runs"
    elif not keep:  # none passes alone, or the set check above refused them and said why
        check.why = check.why or "no effect found passes held out: " + "; ".join(
            f"{e['effect']}: {e['why']}" for e in check.effects)
    else:
        check.deployed = keep
        check.why = ("every effect found passes held out" if len(keep) == len(effects) else
                     "deployed: " + ", ".join(label(c) for c in keep) + "; not: " +
                     "; ".join(f"{e['effect']}: {e['why']}" for e in check.effects if not e["deployed"]))
    return check


def _rows(folds: list[Fold]) -> int:
    return max(1, sum(f.baseline.rows for f in folds))
