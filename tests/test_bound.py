"""The clairvoyant energy bound is a bound: no controller recovers more at its own deviation,
and a larger deviation budget never lowers it; a study with ``bound: true`` reports it."""

from __future__ import annotations

import textwrap

import pandas as pd
import pytest

from controllers.registry import CONTROLLERS
from workbench.sim.metrics import run_metrics, with_deviation
from workbench.sim.scenarios import BrakingProfile, Scenario, SteeringProfile, resolve_driver
from workbench.studies.bound import energy_bound
from workbench.studies.load import load_study
from workbench.studies.rows import BOUND_COLUMNS, SUMMARY_COLUMNS
from workbench.studies.runner import run_all

pytestmark = pytest.mark.slow

SCENARIO_1 = Scenario(  # the paper's scenario 1, shortened: turn from 0.5 s, brake from 2 s
    name="s1_short",
    steering=SteeringProfile(t_start=0.5, lateral_accel_fraction=0.6),
    braking=BrakingProfile(t_start=2.0, decel=0.58),
    duration=5.0,
)


@pytest.mark.parametrize(
    ("controller", "tuning"),
    [("phased_regen", {}), ("sdre", {"Q": [1.0, 0.01, 0.01, 0.001, 0.0]}), ("two_stage", {})],
)
def test_no_controller_beats_the_bound_at_its_own_deviation(car, simulator, controller, tuning):
    driver = resolve_driver(car, SCENARIO_1)
    spec = CONTROLLERS[controller]
    result = simulator.run(driver, spec.build(car, spec.tuning.model_validate(tuning)))
    trace = with_deviation(result.trace, 0.01)
    metrics = run_metrics(trace, driver.braking_start, 0.01)
    budget = metrics["max_deviation_m"]
    bound = energy_bound(car, trace, driver.braking_start, SCENARIO_1.mu, budget)
    assert bound.status == "Solve_Succeeded"
    assert bound.energy_J >= metrics["recuperated_energy_J"]
    # at the run's own speed profile the braking work is the run's: no motor turns more than
    # all of it into electrical energy (measured: 0.90-0.92 of it, the map's efficiency)
    assert bound.energy_J < metrics["braking_energy_J"]
    wider = energy_bound(car, trace, driver.braking_start, SCENARIO_1.mu, 2 * budget)
    assert wider.energy_J >= bound.energy_J * (1 - 1e-6)


def test_a_study_with_bound_true_has_the_bound_columns(tmp_path):
    study = tmp_path / "bound.yaml"
    study.write_text(textwrap.dedent("""\
        name: bound
        bound: true
        scenarios:
          - name: s1_short
            steering: {t_start: 0.5, lateral_accel_fraction: 0.6}
            braking: {t_start: 2.0, decel: 0.58}
            duration: 4.0
        controllers:
          - name: phased_regen
        """))  # fmt: skip
    summary = run_all(load_study(study).runs, tmp_path / "out", jobs=1)
    assert list(summary.columns) == SUMMARY_COLUMNS + BOUND_COLUMNS
    row = pd.read_csv(tmp_path / "out" / "summary.csv").iloc[0]
    assert row.energy_bound_J >= row.recuperated_energy_J
    assert row.energy_pct_of_bound == pytest.approx(
        100 * row.recuperated_energy_J / row.energy_bound_J
    )
