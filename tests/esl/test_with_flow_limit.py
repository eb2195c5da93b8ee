"""The flow-limited cell of the ESL campaign through the standard firmware's flow limiter."""

from felfw.cli.esl import run_comparison


def test_fast_lowering_with_a_full_bucket_levels_once_the_boom_is_flow_limited():
    # at 2000 rpm the pump cannot feed a full-speed lowering and the tilt-in together: straight
    # from the lever the tilt starves (16 deg off, docs/esl.md); through the limiter it holds
    out = run_comparison("RL-80", "bucket-200", ["proposed"], ["lower-fast"], ["full"], flow_limit=True)
    [cell] = out["cells"]
    assert out["flow_limit"] is True and cell["payload_kg"] == 1200
    assert cell["steady_error_deg"] <= 0.5
    assert out["saturated"] == []
