"""Shared fixtures for the simulator and loader-model tests: the reference config sections."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
PAIRS = [("RL-80", "bucket-200"), ("RL-60", "pallet-fork")]


def sections(loader: str, implement: str) -> tuple[dict, dict]:
    """The `loader` and `implement` sections exactly as in deploy/ (independent of felfw.config)."""
    lo = yaml.safe_load((DEPLOY / "loaders" / f"{loader}.yaml").read_text())["loader"]
    im = yaml.safe_load((DEPLOY / "implements" / f"{implement}.yaml").read_text())["implement"]
    return lo, im


@pytest.fixture(params=PAIRS, ids=lambda p: f"{p[0]}+{p[1]}")
def model(request):
    from felfw.model import LoaderModel

    return LoaderModel.from_sections(*sections(*request.param))
