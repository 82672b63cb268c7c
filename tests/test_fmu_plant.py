"""A plant FMU as a study's plant (workbench.sim.fmu_plant): the workbench's own plant, exported
as an FMU and driven as the study's plant, gives the built-in simulator's summary and time
series (the interface loses nothing); a reduced map still runs every controller, the signals
it lacks not available rather than guessed; a bad map is one paragraph before any run, and
nothing is written."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from workbench.cli import app
from workbench.deploy.fmu import write_fmu
from workbench.deploy.targets import generate
from workbench.sim.fmu_plant import own_plant_map
from workbench.sim.simulator import SimulationSettings
from workbench.studies.load import load_study
from workbench.studies.runner import run_all

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

runner = CliRunner()
# the paper's turn on mu 0.3, braking at 1.18 m/s^2 from 2 s: 4 s keep the test short
SCENARIO = {
    "name": "turn_brake",
    "mu": 0.3,
    "duration": 4.0,
    "steering": {"t_start": 0.5, "ramp_s": 1.0, "lateral_accel_fraction": 0.6},
    "braking": {"t_start": 2.0, "ramp_s": 0.5, "decel": 1.18},
}
CONTROLLERS = [
    {"name": "phased_regen"},
    {"name": "sdre", "tunings": {"Q2": {"preset": "Q2"}}},
    {"name": "two_stage", "tunings": {"stability": {"preset": "stability"}}},
]
TIMINGS = ["solve_time_us", "solve_time_median_us", "solve_time_p99_us", "solve_time_max_us",
           "wall_time_s", "run_id"]  # fmt: skip


@pytest.fixture(scope="module")
def plant_fmu(car, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("plant")
    settings = SimulationSettings()
    result = generate(car, "plant", "default", out, settings)
    return write_fmu(result.deployment, out, settings.sample_time)


def _study(folder: Path, name: str, **extra) -> Path:
    data = {"name": name, "scenarios": [SCENARIO], "controllers": CONTROLLERS} | extra
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _run(path: Path, out: Path) -> tuple[pd.DataFrame, dict[str, pd.DataFrame]]:
    loaded = load_study(path)
    summary = run_all(loaded.runs, out, jobs=1)
    series = {
        f"{spec.controller}/{spec.tuning_name}/{spec.information_name}": pd.read_parquet(
            out / "runs" / f"{spec.run_id}.parquet"
        )
        for spec in loaded.runs
    }
    return summary, series


def test_the_own_plant_as_an_fmu_gives_the_built_in_plants_runs(plant_fmu, tmp_path):
    built_in, built_in_series = _run(_study(tmp_path, "built_in"), tmp_path / "a")
    fmu, fmu_series = _run(
        _study(tmp_path, "fmu", plant={"fmu": str(plant_fmu), "map": "workbench"}), tmp_path / "b"
    )
    assert (built_in["status"] == "ok").all() and (fmu["status"] == "ok").all()
    a = (
        built_in.drop(columns=TIMINGS, errors="ignore")
        .set_index(["controller", "tuning"])
        .sort_index()
    )
    b = fmu.drop(columns=TIMINGS, errors="ignore").set_index(["controller", "tuning"]).sort_index()
    numbers = [c for c in a.columns if pd.api.types.is_numeric_dtype(a[c])]
    assert len(numbers) > 20
    np.testing.assert_allclose(b[numbers].to_numpy(float), a[numbers].to_numpy(float),
                               rtol=1e-9, atol=1e-9)  # fmt: skip
    for key, series in built_in_series.items():
        other = fmu_series[key]
        columns = [c for c in series.columns
                   if c not in TIMINGS and not c.endswith("_us")
                   and pd.api.types.is_numeric_dtype(series[c])]  # fmt: skip
        assert len(series) == len(other) == 401
        got, want = other[columns].to_numpy(float), series[columns].to_numpy(float)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_a_reduced_map_runs_and_what_it_lacks_is_not_available(plant_fmu, tmp_path):
    """The map of a car model from another tool: the state, steering and sensed signals, no
    tyre forces, no energies, no road, no pin: the workbench integrates the nominal path and
    the distance itself."""
    full = own_plant_map()
    needed = ["u_f", "v", "r", "phi", "dphi", "omega_1r", "omega_1l", "omega_2r", "omega_2l",
              "x", "y", "psi", "delta", "soc", "f_x", "f_y", "omega_m", "M_m", "V_batt",
              "I_batt", "motor_limit"]  # fmt: skip
    inputs = {k: v for k, v in full.inputs.items() if not k.startswith("road") and k != "pin"}
    kept = ["u_f", "omega_1r", "omega_1l", "omega_2r", "omega_2l", "soc"]
    reduced = {
        "inputs": inputs | {"road[1]": "road[1]"},
        "outputs": {k: full.outputs[k] for k in needed},
        "start": {k: full.start[k] for k in kept},
    }
    summary, series = _run(
        _study(tmp_path, "reduced", plant={"fmu": str(plant_fmu), "map": reduced}), tmp_path / "c"
    )
    _, built_in_series = _run(_study(tmp_path, "built_in"), tmp_path / "d")
    assert (summary["status"] == "ok").all()
    trace, truth = series["sdre/Q2/truth"], built_in_series["sdre/Q2/truth"]
    # what the map gives is the plant's own
    np.testing.assert_allclose(trace["u_f"], truth["u_f"], rtol=1e-9)
    # what it lacks is NaN, and so are the metrics that need it
    assert trace["util_1r"].isna().all() and trace["E_recuperated"].isna().all()
    row = summary.set_index(["controller", "tuning"]).loc[("sdre", "Q2")]
    assert math.isnan(row["max_tyre_utilisation"]) and math.isnan(row["recuperated_energy_J"])
    # the nominal path, integrated here at the sample: near the plant's own, not equal
    gap = float((trace["y_ref"] - truth["y_ref"]).abs().max())
    assert 0.0 < gap < 0.05
    assert math.isfinite(row["max_deviation_m"])


@pytest.mark.parametrize(
    ("change", "named"),
    [
        (lambda m: m["outputs"].update(r="yaw"), "'plant.map.outputs.r' = 'yaw': the FMU has no"),
        (lambda m: m["outputs"].pop("r"), "lacks r"),
        (lambda m: m["outputs"].update(u_f="s_next.r"), "its unit is 'rad/s', but u_f is in m/s"),
        (lambda m: m["inputs"].update(M_rb="s_next.u_f"), "a Real input is needed"),
        (lambda m: m["inputs"].pop("delta_rate"), "lacks delta_rate (or delta)"),
    ],
)  # fmt: skip
def test_a_bad_map_is_one_paragraph_naming_it_and_nothing_is_written(
    plant_fmu, tmp_path, change, named
):
    m = own_plant_map().model_dump()
    change(m)
    path = _study(tmp_path, "bad", plant={"fmu": str(plant_fmu), "map": m})
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(path), "--out", str(out)])
    assert result.exit_code != 0
    message = " ".join(result.output.split())
    assert named in message, message
    assert "Traceback" not in result.output
    assert not out.exists()


def test_a_missing_fmu_file_is_named(tmp_path):
    path = _study(tmp_path, "nofile", plant={"fmu": "car.fmu", "map": "workbench"})
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code != 0 and "'plant.fmu' = 'car.fmu': no such file" in result.output


@pytest.mark.slow
def test_the_nmpc_and_the_estimated_condition_run_alike_on_the_own_plant_fmu(plant_fmu, tmp_path):
    extra = {
        "controllers": [{"name": "nmpc", "tunings": {"energy_rti": {"preset": "energy_rti"}}},
                        {"name": "sdre", "tunings": {"Q2": {"preset": "Q2"}}}],
        "information": {"truth": {}, "estimated": {"state": "estimated", "mu": "estimated"}},
    }  # fmt: skip
    built_in, a_series = _run(_study(tmp_path, "built_in", **extra), tmp_path / "a")
    plant = {"fmu": str(plant_fmu), "map": "workbench"}
    fmu, b_series = _run(_study(tmp_path, "fmu", plant=plant, **extra), tmp_path / "b")
    assert len(built_in) == 4 and (fmu["status"] == "ok").all()
    for key, series in a_series.items():
        other = b_series[key]
        columns = [c for c in series.columns
                   if c not in TIMINGS and not c.endswith("_us")
                   and pd.api.types.is_numeric_dtype(series[c])]  # fmt: skip
        got, want = other[columns].to_numpy(float), series[columns].to_numpy(float)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
