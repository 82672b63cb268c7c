"""``workbench describe``: figures agree with closed forms; bad input is one clean paragraph."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from workbench.cli import app

runner = CliRunner()


@pytest.fixture(scope="module")
def described():
    result = runner.invoke(app, ["describe", "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.output)


def test_describe_json_figures(params, described):
    v = params.vehicle
    loads = described["handling"]["static wheel loads"]["value"]
    assert sum(loads.values()) == pytest.approx(v.m * v.g, rel=1e-6)
    assert loads["2r"] / loads["1r"] == pytest.approx(v.a / v.b, rel=1e-6)
    # cornering stiffness proportional to load -> neutral steer, yaw gain u/L
    C_f = described["handling"]["front axle cornering stiffness"]["value"]
    assert C_f == pytest.approx(2 * params.tyre.lateral.K_per_Fz * loads["1r"], rel=1e-6)
    gain = described["handling"]["yaw-rate gain r/delta at 100 km/h, linear bicycle"]["value"]
    assert gain == pytest.approx(100 / 3.6 / v.L, rel=1e-4)
    nonlinear = described["handling"]["yaw-rate gain r/delta at 100 km/h, 8-DOF model"]["value"]
    assert nonlinear == pytest.approx(gain, rel=0.03)
    force = described["powertrain"]["max regen force at the wheels, 100 km/h"]["value"]
    assert force == pytest.approx(1600, rel=0.03)
    manoeuvre = described["paper manoeuvre at 100 km/h"]
    front = manoeuvre["front axle: braking force available"]["value"]
    rear = manoeuvre["rear axle: braking force available"]["value"]
    # the paper's story (docs/modelling.md): the motor alone nearly uses up the front axle
    assert 0 < front < rear
    assert force < front < 1.2 * force


def test_describe_table_prints(described):
    result = runner.invoke(app, ["describe", "--mu", "0.5"], env={"COLUMNS": "140"})
    assert result.exit_code == 0
    assert "mu = 0.5" in result.output and "neutral steer" in result.output


def test_bad_parameter_file_is_one_paragraph_not_a_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("vehicle:\n  I_w: -1\n")
    result = runner.invoke(app, ["describe", "--params", str(bad)])
    assert result.exit_code == 2
    assert "Traceback" not in result.output
    assert "bad.yaml" in result.output and "vehicle.I_w" in result.output
    assert "greater than 0.01" in result.output


def test_out_of_range_friction_is_rejected():
    result = runner.invoke(app, ["describe", "--mu", "3"])
    assert result.exit_code == 2
    assert "Traceback" not in result.output and "--mu" in result.output
