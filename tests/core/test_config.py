"""Config layering and validation, checked through the CLI as a dealer would meet it."""

import json

import pytest
import yaml

from felfw.config import load_config
from felfw.errors import ConfigError

from .conftest import REPO, felfw


def write(tmp_path, name, data):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def test_reference_config_validates_from_any_directory(tmp_path):
    proc = felfw("config", "validate", "--loader", "RL-80", "--implement", "bucket-200", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "RL-80 + bucket-200" in proc.stdout


def test_reference_numbers_arrive_in_si():
    ref = json.loads((REPO.parent / "shared/reference/loaders.json").read_text()) if (REPO.parent / "shared").exists() else None
    cfg = load_config("RL-60", "pallet-fork")
    assert cfg.loader.lift_cylinder.bore_m == 0.070
    assert cfg.implement.ME_m == 1.10
    assert cfg.full_scale_kg == 900.0  # min(rated 900, fork 1000)
    if ref:
        assert cfg.loader.boom.mass_kg == ref["loaders"]["RL-60"]["boom"]["mass_kg"]


@pytest.mark.parametrize(
    "layer, key_text, problem",
    [
        ({"loader": {"lift_cylinder": {"bore_mm": 80}}}, "loader.lift_cylinder.bore_mm", "unknown key (did you mean bore_m?)"),
        ({"scheduler": {"rate_hz": "fast"}}, "scheduler.rate_hz = 'fast'", "expected a number"),
        ({"loader": {"lift_cylinder": {"bore_m": 80}}}, "loader.lift_cylinder.bore_m = 80", "expected metres (0.02..0.3)"),
        ({"hydraulics": {"relief_pressure_bar": 1.9e7}}, "hydraulics.relief_pressure_bar", "expected bar (20..450)"),
        ({"plugins": {"src": {"type": "core.constant", "rate_hz": 30, "params": {"signal": "x"}}}},
         "plugins.src.rate_hz = 30", "must divide scheduler.rate_hz = 100"),
        ({"plugins": {"src": {"type": "core.constant", "params": {"signal": "x", "valeu": 1}}}},
         "plugins.src.params.valeu", "unknown key (did you mean value?)"),
        ({"plugins": {"src": {"type": "core.nonexistent"}}}, "plugins.src.type", "unknown plugin type 'core.nonexistent'"),
    ],
)
def test_bad_config_gives_one_clear_line(tmp_path, layer, key_text, problem):
    machine = write(tmp_path, "tractor-17.yaml", layer)
    proc = felfw("config", "validate", "--config", machine)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert str(machine) in lines[0] or "tractor-17.yaml" in lines[0]
    assert key_text in lines[0] and problem in lines[0], lines[0]


def test_error_blames_the_layer_that_set_the_key(tmp_path):
    machine = write(tmp_path, "m.yaml", {"calibration": {"theta1_offset_deg": 1.0}})
    bad = write(tmp_path, "bad.yaml", {"implement": {"ME_m": 900}})  # mm where metres are expected
    with pytest.raises(ConfigError, match=r"bad\.yaml: implement\.ME_m = 900: expected metres"):
        load_config("RL-80", "bucket-200", files=[machine, bad])


def test_swapping_implement_keeps_machine_calibration(tmp_path):
    machine = write(tmp_path, "m.yaml", {"machine": {"name": "farm-7"}, "calibration": {"theta1_offset_deg": 1.25}})
    a = load_config("RL-80", "bucket-200", files=[machine])
    b = load_config("RL-80", "pallet-fork", files=[machine])
    c = load_config("RL-60", "pallet-fork", files=[machine])
    assert a.calibration.theta1_offset_deg == b.calibration.theta1_offset_deg == c.calibration.theta1_offset_deg == 1.25
    assert a.implement.name == "bucket-200" and b.implement.name == "pallet-fork"
    assert c.loader.model == "RL-60" and c.machine.name == "farm-7"
    assert b.implement.max_payload_kg == 1000 and a.loader.lift_cylinder == b.loader.lift_cylinder


def test_unknown_loader_lists_the_known_ones():
    proc = felfw("config", "validate", "--loader", "RL-90")
    assert proc.returncode == 2
    assert proc.stderr.strip() == "felfw: unknown loader 'RL-90': available RL-60, RL-80"


def test_yaml_syntax_error_names_file_and_line(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("plugins:\n  a: {type: core.constant\n")
    proc = felfw("config", "validate", "--config", p)
    assert proc.returncode == 2 and "broken.yaml: line" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_schema_is_json_and_lists_sections():
    proc = felfw("config", "schema", check=True)
    schema = json.loads(proc.stdout)
    assert {"loader", "implement", "hydraulics", "plugins"} <= set(schema["properties"])
