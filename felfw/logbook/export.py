"""A log as a run of the CSV + dataset.json format (../shared/reference/loaders.md), so that
logs from the machine feed ``felfw payload`` and ``felfw identify``.

Rows: one per valid sample of the fastest required signal (in the firmware every signal of a
tick carries the same stamp, so the other columns line up exactly). Each other column takes
its latest sample at or before the row's stamp (what the firmware itself would read from a
slower signal), but only while that sample is valid and younger than the signal's own sample
period: a lost sample is never bridged. A row that would need a stale, missing or invalid
value is dropped and counted, never filled in. An optional column that
would cost more than ``OPTIONAL_MIN_SHARE`` of the rows is left out instead, with the reason.
``t`` starts at 0 at the first row; the stamp it started at is kept in the manifest entry.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from felfw.dataset import MANIFEST, OPTIONAL_COLUMNS, REQUIRED_COLUMNS, TRUTH_COLUMN, Run, read_dataset, write_dataset
from felfw.errors import DataError
from felfw.logbook.reader import LogData, SignalTrace, read_log

HOLD_FRACTION = 0.999  # of a column's own period: the age its latest sample may have
OPTIONAL_MIN_SHARE = 0.99


def _period(tr: SignalTrace) -> float:
    d = np.diff(tr.stamp)
    d = d[d > 0]
    return float(np.median(d)) if d.size else 0.0


def _check_increasing(tr: SignalTrace, where: str) -> None:
    back = np.flatnonzero(np.diff(tr.stamp) < 0)
    if back.size:
        i = int(back[0]) + 1
        raise DataError(
            f"{where}: signal {tr.name}: stamp goes back from {tr.stamp[i - 1]:.6g} s to {tr.stamp[i]:.6g} s "
            f"at sample {i} (the firmware restarted?); export each run's log on its own"
        )


def _held(tr: SignalTrace, t: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(values at t, usable mask): latest sample at or before t, valid and younger than a period."""
    idx = np.searchsorted(tr.stamp, t, side="right") - 1
    ok = idx >= 0
    safe = np.where(ok, idx, 0)
    age = t - tr.stamp[safe]
    ok &= tr.valid[safe] & np.isfinite(tr.value[safe]) & (age < HOLD_FRACTION * period if period > 0 else age == 0)
    return tr.value[safe], ok


def log_to_run(log: LogData, file: str, role: str, payload_kg: float | None = None) -> tuple[Run, dict[str, Any]]:
    """One run from a log, and a report of what went in and what was dropped."""
    where = ", ".join(log.paths)
    missing = [c for c in REQUIRED_COLUMNS[1:] if c not in log.signals]
    if missing:
        raise DataError(f"{where}: the log has no {', '.join(missing)}: a run needs "
                        f"{', '.join(REQUIRED_COLUMNS[1:])} (it has {', '.join(sorted(log.signals)) or 'no signals'})")
    traces = {c: log.signals[c] for c in REQUIRED_COLUMNS[1:] + OPTIONAL_COLUMNS if c in log.signals}
    for tr in traces.values():
        _check_increasing(tr, where)
    base = max(REQUIRED_COLUMNS[1:], key=lambda c: traces[c].stamp.size)
    rows = np.unique(traces[base].stamp[traces[base].valid])
    if rows.size < 2:
        raise DataError(f"{where}: signal {base} has {rows.size} valid samples; a run needs at least 2")
    values: dict[str, np.ndarray] = {}
    usable: dict[str, np.ndarray] = {}
    for c, tr in traces.items():
        values[c], usable[c] = _held(tr, rows, _period(tr))
    keep = np.logical_and.reduce([usable[c] for c in REQUIRED_COLUMNS[1:]])
    report: dict[str, Any] = {"rows_from": base, "candidate_rows": int(rows.size), "left_out": {}}
    report["dropped_rows_required"] = int(rows.size - np.count_nonzero(keep))
    columns = list(REQUIRED_COLUMNS[1:])
    for c in OPTIONAL_COLUMNS:
        if c not in traces:
            continue
        share = np.count_nonzero(usable[c] & keep) / max(1, np.count_nonzero(keep))
        if share < OPTIONAL_MIN_SHARE:
            report["left_out"][c] = f"valid and fresh in {100 * share:.1f}% of the rows"
            continue
        columns.append(c)
    before = np.count_nonzero(keep)
    for c in columns[len(REQUIRED_COLUMNS) - 1:]:
        keep &= usable[c]
    report["dropped_rows_optional"] = int(before - np.count_nonzero(keep))
    t_rows = rows[keep]
    if t_rows.size < 2:
        raise DataError(f"{where}: only {t_rows.size} rows have every required signal valid and fresh")
    data = {"t": t_rows - t_rows[0]}
    data.update({c: values[c][keep] for c in columns})
    if payload_kg is None and TRUTH_COLUMN in data:
        truth = data[TRUTH_COLUMN]
        if float(np.ptp(truth)) <= 1e-9 * max(1.0, float(np.max(np.abs(truth)))):
            payload_kg = float(truth[0])  # the simulator's constant true payload
    meta = {"source_log": [Path(p).name for p in log.paths], "t0_stamp_s": float(t_rows[0])}
    rec = {f.metadata.get("recording_id") for f in log.files} - {None}
    if len(rec) == 1:
        meta["recording_id"] = rec.pop()
    report.update(rows=int(t_rows.size), columns=["t"] + columns, payload_kg=payload_kg)
    return Run(file, role, payload_kg, data, meta), report


def export_dataset(
    logs: Sequence[Sequence[str]],
    out_dir: str | Path,
    loader: str | None = None,
    implement: str | None = None,
    role: str = "test",
    payload_kg: float | None = None,
) -> dict[str, Any]:
    """Write each log (a list of the files of one recording) as a run of the data set in
    ``out_dir``; runs already in that data set are kept. Returns a JSON-able report."""
    out = Path(out_dir)
    existing: list[Run] = []
    if (out / MANIFEST).is_file():
        ds = read_dataset(out)
        for what, have, want in (("loader", ds.loader, loader), ("implement", ds.implement, implement)):
            if want is not None and want != have:
                raise DataError(f"{out / MANIFEST}: the data set is for {what} {have}, not {want}")
        loader, implement, existing = ds.loader, ds.implement, list(ds.runs)
    runs, reports = [], []
    taken = {r.file for r in existing}
    for files in logs:
        log = read_log(files)
        name = Path(log.paths[0]).stem
        name = name[:-5] if name[-5:-4] == "-" and name[-4:].isdigit() else name  # rotated part: the recording's name
        file = f"{name}.csv"
        if file in taken:
            raise DataError(f"{out / MANIFEST}: already has a run {file}; export into another folder or rename the log")
        taken.add(file)
        loader = loader or _from_catalogue(log, "loader")
        implement = implement or _from_catalogue(log, "implement")
        run, rep = log_to_run(log, file, role, payload_kg)
        runs.append(run)
        reports.append({"file": file, "logs": log.paths, "complete_log": log.complete, **rep})
    if not loader or not implement:
        raise DataError(f"{out}: the log does not name its loader and implement; pass --loader and --implement")
    write_dataset(out, loader, implement, existing + runs)
    return {"dataset": str(out), "loader": loader, "implement": implement, "runs": reports,
            "kept_runs": [r.file for r in existing]}


def _from_catalogue(log: LogData, key: str) -> str | None:
    return next((d[key] for d in log.meta_docs() if isinstance(d.get(key), str)), None)
