"""The wall-time estimate of `workbench run` (workbench.studies.runner.estimated_wall_s): the
runs at the per-sample cost this machine measured for their kind (from stored runs), the
controllers' builds shared out over the workers, the starts and the report's figures; with the
estimate's inputs fixed here, not the clock."""

from __future__ import annotations

import json
import os
import textwrap

import pytest

from controllers.registry import CONTROLLERS
from workbench.studies.load import load_study
from workbench.studies.runner import (
    CLIENT_START_S,
    FIGURE_S,
    WORKER_START_S,
    estimated_wall_s,
    measured_costs,
    run_s,
)

STUDY = """\
name: estimate
scenarios:
  - {name: a, mu: 0.3, duration: 4.0, braking: {t_start: 1.0, ramp_s: 0.3, decel: 1.18},
     steering: {t_start: 0.2, ramp_s: 0.5, lateral_accel_fraction: 0.6}}
  - {name: b, mu: 0.3, duration: 2.0, braking: {t_start: 1.0, ramp_s: 0.3, decel: 1.18},
     steering: {t_start: 0.2, ramp_s: 0.5, lateral_accel_fraction: 0.6}}
controllers:
  - name: friction_only
  - name: sdre
    tunings: {Q1: {preset: Q1}, Q2: {preset: Q2}}
information:
  truth: {}
  estimated: {state: estimated}
"""


def _stored(folder, name, controller, info_state, wall_s, duration, status="ok"):
    row = {"controller": controller, "info_state": info_state, "info_mu": "truth",
           "status": status, "wall_time_s": wall_s,
           "record": {"scenario": {"duration": duration},
                      "simulation": {"controller_rate_hz": 100.0}}}  # fmt: skip
    (folder / "runs").mkdir(parents=True, exist_ok=True)
    (folder / "runs" / f"{name}.json").write_text(json.dumps(row))


@pytest.fixture
def measured(tmp_path):
    old = tmp_path / "earlier"
    # friction_only: 100 µs a sample, and one run of 300 (the median takes 100); a failed
    # run's time says nothing of a whole run and is left out
    for i, wall in enumerate([0.2, 0.2, 0.6]):
        _stored(old, f"f{i}", "friction_only", "truth", wall, 20.0)
    _stored(old, "failed", "friction_only", "truth", 50.0, 20.0, status="failed")
    _stored(old, "sdre", "sdre", "truth", 1.0, 10.0)  # 1000 µs a sample
    _stored(old, "sdre_est", "sdre", "estimated", 3.0, 10.0)  # 3000 µs with the VSE
    return measured_costs([old, tmp_path / "nothing_here"])


def test_the_calibration_is_the_median_cost_per_sample_of_the_ok_runs_by_kind(measured):
    assert measured.sample_us == {("friction_only", False): pytest.approx(100.0),
                                  ("sdre", False): pytest.approx(1000.0),
                                  ("sdre", True): pytest.approx(3000.0)}  # fmt: skip


def test_the_estimate_adds_the_measured_runs_the_builds_the_starts_and_the_figures(
    measured, tmp_path
):
    path = tmp_path / "study.yaml"
    path.write_text(textwrap.dedent(STUDY))
    specs = load_study(path).runs
    # truth runs once per scenario and tuning; estimated ones as well (one seed): 12 runs
    assert len(specs) == 12
    samples = {"a": 400, "b": 200}
    cost = {("friction_only", False): 100e-6, ("sdre", False): 1000e-6,
            ("sdre", True): 3000e-6, ("friction_only", True): None}  # fmt: skip
    for spec in specs:
        kind = (spec.controller, spec.information.uses_estimator)
        if cost[kind] is not None:
            assert run_s(spec, measured) == pytest.approx(samples[spec.scenario.name] * cost[kind])
    runs = sum(run_s(spec, measured) for spec in specs)
    sdre = CONTROLLERS["sdre"]
    build = sum(sdre.build_s(sdre.tuning.model_validate(sdre.presets[t])) for t in ("Q1", "Q2"))
    build += CONTROLLERS["friction_only"].build_s(CONTROLLERS["friction_only"].tuning())
    # each configuration runs 4 times (2 scenarios x 2 conditions): each of 2 workers builds it
    figures = 6 * 2 + 2  # per scenario, and one estimation figure per scenario and condition
    want = (runs + 2 * build) / 2 + CLIENT_START_S + WORKER_START_S + FIGURE_S * figures
    assert estimated_wall_s(specs, 2, measured) == pytest.approx(want)
    # the calibration moves the estimate: without it the model's costs hold
    assert estimated_wall_s(specs, 2) != pytest.approx(want)


def test_a_configuration_built_here_before_costs_its_latest_measured_build(tmp_path):
    path = tmp_path / "study.yaml"
    path.write_text(textwrap.dedent(STUDY))
    specs = load_study(path).runs
    q1 = next(s for s in specs if s.tuning_name == "Q1")
    folder = tmp_path / "earlier" / "runs"
    folder.mkdir(parents=True)
    for name, build in (("cold", 14.0), ("cached", 0.7), ("had_it", 0.001)):
        row = {"controller": "sdre", "status": "ok", "wall_time_s": 1.0,
               "record": {"scenario": {"duration": 4.0}, "tuning": q1.tuning,
                          "simulation": {"controller_rate_hz": 100.0},
                          "controller_build_s": build}}  # fmt: skip
        (folder / f"{name}.json").write_text(json.dumps(row))
    # oldest first: a cold compile, then a load from the compile cache, then a worker that had
    # it already (below BUILT_S: no build); the latest build is the load
    os.utime(folder / "cold.json", (100, 100))
    os.utime(folder / "cached.json", (200, 200))
    os.utime(folder / "had_it.json", (300, 300))
    measured = measured_costs([tmp_path / "earlier"])
    assert list(measured.build_s.values()) == [pytest.approx(0.7)]
    cold = estimated_wall_s([q1], 1)
    warm = estimated_wall_s([q1], 1, measured)
    sdre = CONTROLLERS["sdre"]
    saved = sdre.build_s(sdre.tuning.model_validate(q1.tuning)) - 0.7
    assert cold - warm == pytest.approx(saved + run_s(q1) - run_s(q1, measured))
