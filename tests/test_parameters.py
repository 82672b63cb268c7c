"""Parameter files: typed and frozen; a bad value gets one clear message naming file, key, range."""

from __future__ import annotations

import pydantic
import pytest
import yaml

from models.parameters import ParameterError, load_params


def write(tmp_path, content: dict | str):
    path = tmp_path / "override.yaml"
    path.write_text(content if isinstance(content, str) else yaml.safe_dump(content))
    return path


def test_defaults_are_the_paper_table_1(params):
    v = params.vehicle
    assert (v.m, v.a, v.b, v.I_z, v.l, v.I_w) == (1737.0, 1.4591, 1.2429, 2877.0, 0.765, 1.1)
    assert params.tyre.lateral.C == 1.3 and params.tyre.lateral.E == -3.0
    assert pytest.approx(2.702) == v.L


def test_parameters_are_frozen(params):
    with pytest.raises(pydantic.ValidationError):
        params.vehicle.m = 1.0


def test_override_replaces_only_named_keys(tmp_path):
    p = load_params(write(tmp_path, {"vehicle": {"m": 1900.0}, "battery": {"soc_initial": 0.8}}))
    assert p.vehicle.m == 1900.0 and p.vehicle.a == 1.4591
    assert p.battery.soc_initial == 0.8 and p.battery.modules_in_series == 30


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ({"vehicle": {"m": -5}}, ["override.yaml", "vehicle.m", "-5", "greater than 100"]),
        ({"vehicle": {"R": "big"}}, ["override.yaml", "vehicle.R", "'big'", "valid number"]),
        ({"vehicle": {"mass": 1700}}, ["override.yaml", "vehicle.mass", "not a known parameter"]),
        ({"tyre": {"lateral": {"C": 2.5}}}, ["override.yaml", "tyre.lateral.C", "less than 2"]),
        ({"motor": {"gear_ratio": 0}}, ["override.yaml", "motor.gear_ratio", "greater than 1"]),
        (
            {"battery": {"temperature_C": 80}},
            ["override.yaml", "battery.temperature_C", "0.0..41.0"],
        ),
        (
            {"battery": {"modules": 3}},
            ["override.yaml", "battery.modules", "not a known parameter"],
        ),
        ({"chassis": {}}, ["override.yaml", "section 'chassis'", "allowed sections"]),
        (
            {"vehicle": {"c_phi1": 1000.0, "c_phi2": 1000.0}},
            ["override.yaml", "m g h_roll", "rolls over"],
        ),
    ],
)
def test_bad_values_name_file_key_and_allowed_range(tmp_path, override, expected):
    with pytest.raises(ParameterError) as info:
        load_params(write(tmp_path, override))
    message = str(info.value)
    for part in expected:
        assert part in message
    assert "\n" not in message  # one paragraph


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ParameterError, match="file not found"):
        load_params(tmp_path / "nope.yaml")
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_params(write(tmp_path, "vehicle: [1, 2"))
    with pytest.raises(ParameterError, match="expected a mapping"):
        load_params(write(tmp_path, "- 1\n- 2\n"))
