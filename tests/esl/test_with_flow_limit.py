"""The full-bucket lowering cells of the ESL campaign through the standard firmware's flow limiter:
the issue's acceptance (steady <= 0.5 deg, transient peak <= 2 deg) where the pump is short."""

import pytest

from felfw.cli.esl import run_comparison


@pytest.fixture(scope="module")
def cells():
    out = run_comparison("RL-80", "bucket-200", ["proposed"], ["lower-fast", "lower-pulsed"], ["full"], flow_limit=True)
    assert out["flow_limit"] is True
    return {c["scenario"]: c for c in out["cells"]}, out


@pytest.mark.parametrize("scenario", ["lower-fast", "lower-pulsed"])
def test_full_bucket_lowering_levels_through_the_flow_limiter(cells, scenario):
    # at 2000 rpm the pump cannot feed a full-speed lowering and the tilt-in together: straight
    # from the lever the tilt starves (16 deg off, docs/esl.md). Through the limiter, with the
    # boom rate from the lift valve and the drain-aware supply cap, it holds (measured steady
    # 0.04 / 0.09 deg, peak 0.71 / 1.16 deg; 3.2 / 4.3 deg before either)
    by_name, out = cells
    cell = by_name[scenario]
    assert cell["payload_kg"] == 1200
    assert cell["steady_error_deg"] <= 0.5
    assert cell["peak_error_deg"] <= 2.0
    assert out["saturated"] == [] and out["tool_at_stop"] == []
