"""Every runtime dependency installs on the aarch64 cab computer from wheels alone
(deploy/check_aarch64_wheels.py). The download is large: the full check is opt-in (slow)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.deploy.conftest import DEPLOY, REPO, deploy_module


def test_pi_os_glibc_accepts_every_manylinux_tag_up_to_2_36():
    check = deploy_module("check_aarch64_wheels.py")
    tags = check.glibc_platforms("2.36")
    assert tags[0] == "manylinux2014_aarch64" and tags[-1] == "manylinux_2_36_aarch64"
    assert "manylinux_2_28_aarch64" in tags and len(tags) == 1 + (36 - 17 + 1)
    with pytest.raises(ValueError, match="2.17 or newer"):
        check.glibc_platforms("2.12")
    deps = check.runtime_dependencies(REPO / "pyproject.toml")
    assert any(d.startswith("eclipse-zenoh") for d in deps) and any(d.startswith("numpy") for d in deps)


@pytest.mark.slow
def test_every_runtime_dependency_has_an_aarch64_wheel_for_raspberry_pi_os(tmp_path):
    proc = subprocess.run([sys.executable, str(DEPLOY / "check_aarch64_wheels.py"), "--json", "--keep", str(tmp_path)],
                          capture_output=True, text=True, timeout=1800)
    result = json.loads(proc.stdout)
    assert proc.returncode == 0 and result["ok"], result["error"]
    names = {w["name"].lower().replace("_", "-"): w for w in result["wheels"]}
    # the compiled ones are the reason for this check: each must be an aarch64 wheel
    for compiled in ("eclipse-zenoh", "numpy", "scipy", "pydantic-core", "statsmodels", "matplotlib"):
        assert compiled in names, f"{compiled} missing from the resolution"
        assert "aarch64" in names[compiled]["platform"], names[compiled]
    assert result["not_wheels"] == [] and all(p.suffix == ".whl" for p in tmp_path.iterdir())
