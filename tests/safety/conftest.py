"""Shared fixtures: a payload calibration of the simulated RL-80 + bucket-200 (3 s), so the
fault matrix can show payload_valid falling from 1."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def payload_calibration(tmp_path_factory):
    from felfw.cli.demo import calibrate_payload

    return calibrate_payload(tmp_path_factory.mktemp("payload-calibration"), seed=0)
