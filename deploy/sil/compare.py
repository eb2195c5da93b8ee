"""Compare the traces of two runs of one scenario (in-process and split across hosts).

Lockstep carries every float exactly (docs/keys.md), so the verdict is bit identity: the same
number of ticks and the same 64-bit pattern in every sample of every shared signal (NaN
where the other has NaN). The figures say where and by how much a run diverged otherwise.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np


def load_trace(path, part: str = "sig") -> dict[str, np.ndarray]:
    """A `felfw sil firmware` trace (.npz) as {'t': ..., name: array}; part: sig, valid or stamp."""
    with np.load(path) as data:
        out = {"t": data["t"].copy()}
        out.update({key.split(".", 1)[1]: data[key].copy() for key in data.files if key.startswith(part + ".")})
        return out


def _first_difference(a: np.ndarray, b: np.ndarray) -> int | None:
    n = min(a.size, b.size)
    differs = a[:n].view(np.uint64) != b[:n].view(np.uint64)
    idx = np.flatnonzero(differs)
    if idx.size:
        return int(idx[0])
    return n if a.size != b.size else None


def compare_traces(reference: Mapping[str, np.ndarray], split: Mapping[str, np.ndarray]) -> dict:
    """{'identical': bool, 'ticks': (ref, split), 'signals': n, 'mismatched': {name: figures}, ...}."""
    shared = sorted((set(reference) & set(split)) - {"t"})
    mismatched: dict[str, dict] = {}
    for name in shared:
        a = np.ascontiguousarray(reference[name], dtype=np.float64)
        b = np.ascontiguousarray(split[name], dtype=np.float64)
        first = _first_difference(a, b)
        if first is None:
            continue
        n = min(a.size, b.size)
        both = np.isfinite(a[:n]) & np.isfinite(b[:n])
        nan_mismatch = int(np.count_nonzero(np.isnan(a[:n]) != np.isnan(b[:n])))
        mismatched[name] = {
            "first_tick": first,
            "max_abs_diff": float(np.max(np.abs(a[:n][both] - b[:n][both]))) if both.any() else None,
            "nan_mismatches": nan_mismatch,
            "ticks": [int(a.size), int(b.size)],
        }
    t_ref, t_split = reference.get("t"), split.get("t")
    same_clock = t_ref is not None and t_split is not None and _first_difference(
        np.asarray(t_ref, np.float64), np.asarray(t_split, np.float64)) is None
    return {
        "identical": bool(shared) and not mismatched and same_clock,
        "ticks": [int(np.size(t_ref)) if t_ref is not None else 0, int(np.size(t_split)) if t_split is not None else 0],
        "same_clock": same_clock,
        "signals": len(shared),
        "mismatched": mismatched,
        "only_in_reference": sorted(set(reference) - set(split) - {"t"}),
        "only_in_split": sorted(set(split) - set(reference) - {"t"}),
    }
