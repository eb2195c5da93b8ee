"""Benchmark (not a test): felfw identify on a data set of 14 runs at 100 Hz, the issue's size.

    python -m tests.identify.bench_identify [EFFECT]

Records the simulator's data set (10 calibration runs lifting and lowering, 4 test lifts, one
hidden effect) and times the whole command in a fresh process, with and without the report
folder (the issue's budget: 30 s on this machine).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .sim_sets import CALIBRATION_PLAN, EFFECTS, TEST_PLAN, MoveTimes, effect_dataset

# two more calibration runs than the tests' plan: 10 + 4 = 14 runs
PLAN = CALIBRATION_PLAN + [(0.4, 0.9, -5.0, False), (0.35, 0.55, 6.0, True)]


def main(effect: str = "angle-offset") -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / effect
        ds = effect_dataset(root, effect, MoveTimes(Path(tmp)), calibration=PLAN, test=TEST_PLAN)
        samples = sum(len(r) for r in ds.runs)
        out = {"effect": effect, "runs": len(ds.runs), "samples": samples, "rate_hz": 100}
        for label, extra in (("json", []), ("json_and_report", ["--report", str(Path(tmp) / "report")])):
            t0 = time.perf_counter()
            proc = subprocess.run(["felfw", "identify", str(root), "--model", EFFECTS[effect].model, "--json", *extra],
                                  capture_output=True, text=True, check=True)
            out[f"wall_s_{label}"] = round(time.perf_counter() - t0, 2)
            doc = json.loads(proc.stdout)
            out[f"in_command_s_{label}"] = doc["elapsed_s"]
        out["selected"] = doc["selected"]
        out["max_error_fs_pct"] = {"before": doc["baseline"]["max_error_fs_pct"], "after": doc["after"]["max_error_fs_pct"]}
    return out


if __name__ == "__main__":
    print(json.dumps(main(*sys.argv[1:2])))
