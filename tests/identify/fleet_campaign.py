"""The fleet campaign of docs/identify.md ("The fleet"): `felfw identify --sil --machine K` on
fleet machines 1..N of each loader, one process each, and the table of online and offline
errors with the p95 over the machines.

    python -m tests.identify.fleet_campaign OUT [--machines 8] [--loaders RL-60,RL-80] [--model moment]
    python -m tests.identify.fleet_campaign OUT --table      # the table of the runs already in OUT

Each run's JSON is OUT/<loader>-m<K>.json; a run whose JSON exists is not repeated.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np


def run(out: Path, loader: str, k: int, model: str) -> dict:
    path = out / f"{loader}-m{k}.json"
    if not path.exists():
        cmd = [sys.executable, "-c", "from felfw.cli.main import main; main()", "identify", "--sil", "--loader", loader,
               "--machine", str(k), "--model", model, "-o", str(out / f"{loader}-m{k}"), "--json"]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise SystemExit(f"{loader} machine {k}: exit {res.returncode}: {res.stderr.strip()[-400:]}")
        path.write_text(res.stdout)
    return json.loads(path.read_text())


def p95(x: list) -> float | None:
    x = [v for v in x if v is not None]
    return round(float(np.percentile(x, 95)), 3) if x else None


def table(runs: dict[int, dict], loader: str) -> str:
    rows = ["| machine | online before | online after (deployed) | firmware on the after lifts | untrusted b/a | found | deployed | "
            "verdict | offline before -> after | nested held-out torque RMS base -> chosen [N m] | nested weighing RMS [kg] |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    cols: dict[str, list] = {"before": [], "after": [], "same": [], "off_b": [], "off_a": []}
    verdicts: dict[str, int] = {}
    for k, r in sorted(runs.items()):
        m = r["model"]
        same = r.get("after_firmware") or {"max_error_fs_pct": None}  # absent before the nested check (main 7f71896)
        nested = (m.get("nested") or {}).get("overall") or {}
        off = m["offline"]
        cols["before"].append(r["before"]["max_error_fs_pct"])
        cols["after"].append(r["after"]["max_error_fs_pct"])
        cols["same"].append(same["max_error_fs_pct"])
        cols["off_b"].append(off["before_max_error_fs_pct"])
        cols["off_a"].append(off["after_max_error_fs_pct"])
        verdicts[m["verdict"]] = verdicts.get(m["verdict"], 0) + 1
        rows.append(f"| {k} | {r['before']['max_error_fs_pct']} | {r['after']['max_error_fs_pct']} | {same['max_error_fs_pct']} "
                    f"| {r['before']['untrusted_lifts']}/{r['after']['untrusted_lifts']} | {', '.join(m.get('found', [])) or '-'} "
                    f"| {', '.join(m['selected']) or '-'} | {m['verdict']} | {off['before_max_error_fs_pct']} -> {off['after_max_error_fs_pct']} "
                    f"| {nested.get('held_out_rms_baseline_Nm', '')} -> {nested.get('held_out_rms_selected_Nm', '')} "
                    f"| {nested.get('weighing_rms_baseline_kg', '')} -> {nested.get('weighing_rms_selected_kg', '')} |")
    rows.append("")
    rows.append(f"{loader}: p95 online before {p95(cols['before'])}, after {p95(cols['after'])} (firmware's own on the after lifts "
                f"{p95(cols['same'])}); offline before {p95(cols['off_b'])} after {p95(cols['off_a'])}; verdicts {verdicts}")
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--machines", type=int, default=8)
    ap.add_argument("--loaders", default="RL-60,RL-80")
    ap.add_argument("--model", default="moment")
    ap.add_argument("--table", action="store_true")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    for loader in a.loaders.split(","):
        runs = {}
        for k in range(1, a.machines + 1):
            if a.table and not (a.out / f"{loader}-m{k}.json").exists():
                continue
            runs[k] = run(a.out, loader, k, a.model)
            if not a.table:
                print(f"{loader} machine {k} done", file=sys.stderr, flush=True)
        print(f"\n**{loader} + bucket-200, {a.model}**\n")
        print(table(runs, loader))


if __name__ == "__main__":
    main()
