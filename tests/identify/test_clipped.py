"""identify reads a chamber at its transducer's floor as the firmware does (issue 15; RL-80
fleet machine 2, docs/identify.md): the null set's rod-side transducer reading 0.7 bar low, so
that while the boom is lowered (the chamber at 0 bar gauge, the nominal plant's cavitation
floor) 66-92 % of its readings clip at 0. The firmware reads the clipped ones as the clipped
noise's mean (felfw.estimation.quasi_static.run_readings) and weighs well; identify took them
at face value, read the chamber 0.7 bar high in lowering only, and saw a residual twice the
noise floor that nothing in the firmware's model leaves there."""

from __future__ import annotations

import numpy as np
import pytest

from felfw.dataset import Run, read_dataset, write_dataset
from felfw.estimation.identified import IdentifiedModel
from felfw.estimation.offline import IDENTIFIED, calibrate_dataset, estimate_run
from felfw.identify.floor import FLOOR_RATIO
from felfw.identify.pipeline import identify

BAR = 1e5
LOW_BAR = 0.7  # the transducer's offset: 1.4 noise stds, as machine 2's p2b (0.68 bar under the floor)


@pytest.fixture(scope="module")
def low_p1b(sim_sets, tmp_path_factory):
    """The null set as a p1b transducer 0.7 bar low records it: max(p - 0.7 bar, 0) of the
    recorded max(p + noise, 0) is max(p + noise - 0.7 bar, 0), the low transducer's own reading."""
    ds = read_dataset(sim_sets.path("null"))
    runs = [Run(r.file, r.role, r.payload_kg, {**r.data, "p1b": np.maximum(r.data["p1b"] - LOW_BAR * BAR, 0.0)}, r.meta)
            for r in ds.runs]
    root = write_dataset(tmp_path_factory.mktemp("low-p1b") / "set", ds.loader, ds.implement, runs).root
    low = read_dataset(root)
    return low, identify(low, sim_sets.terms)


def test_a_chamber_clipped_below_the_floor_leaves_nothing_to_explain(low_p1b):
    """The offset is the same wherever the transducer reads: the firmware's force bias takes it
    up, so against the firmware's model there is nothing to explain (at face value: 2.0 x the
    floor, 'unexplained')."""
    _, ident = low_p1b
    out = ident.as_dict()
    assert out["verdict"] == "nothing to explain" and out["selected"] == [], (out["verdict"], out["found"])
    assert out["baseline"]["floor_ratio"] <= FLOOR_RATIO


def test_the_clipped_windows_read_the_chamber_behind_the_offset(low_p1b):
    """In the lowerings' windows whose median is the floor, p1b reads the low transducer's mean
    reading, -0.7 bar (the chamber at 0 bar), within 0.1 bar; at face value it read 0."""
    _, ident = low_p1b
    lowered = [p for p in ident.calibration if np.all(p.direction < 0)]
    clipped = np.concatenate([p.pressures["p1b"][[np.mean(p.full.p1b[p.index][a:b] == 0.0) >= 0.5
                                                  for a, b in zip(p.starts, p.stops)]] for p in lowered])
    assert clipped.size >= 50
    assert abs(float(np.mean(clipped)) / BAR + LOW_BAR) <= 0.1, float(np.mean(clipped)) / BAR


def test_identify_weighs_a_clipped_run_as_the_firmware_does(low_p1b, sim_sets):
    """The firmware's calibration as identify's baseline (IdentifiedModel.from_calibration)
    weighs the lowering whose p1b is 92 % clipped as felfw payload estimate does, to 1e-6 kg
    (at face value, as it weighed before, 9.2 kg lighter)."""
    low, _ = low_p1b
    calset = calibrate_dataset(low, sim_sets.terms, only=("friction",))
    model = IdentifiedModel.from_calibration(sim_sets.terms, low.loader, low.implement, calset.methods["friction"])
    run = next(r for r in low.runs if r.file.startswith("cal-05-lower"))
    assert np.mean(run["p1b"][len(run.t) // 3: 2 * len(run.t) // 3] == 0.0) > 0.8
    firmware = estimate_run(run, sim_sets.terms, calset, "friction")
    assert firmware.direction == -1
    assert abs(estimate_run(run, sim_sets.terms, model, IDENTIFIED).estimate_kg - firmware.estimate_kg) <= 1e-6
