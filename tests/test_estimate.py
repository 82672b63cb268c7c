"""The wall-time estimate of `workbench run` (workbench.studies.estimate.estimated_wall_s): the
runs at the per-sample cost this machine measured for their kind (from stored runs), the
controllers' builds shared out over the workers, the starts and the report's figures; with the
estimate's inputs fixed here, not the clock."""

from __future__ import annotations

import dataclasses
import json
import os
import textwrap
from pathlib import Path

import pytest
import yaml

from controllers.registry import CONTROLLERS
from workbench.studies.estimate import (
    Measured,
    estimated_wall_s,
    measured_costs,
    run_kind,
    run_s,
)
from workbench.studies.load import load_study

ROOT = Path(__file__).resolve().parents[1]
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


# the estimate's model constants, set to round values wherever they are read, so that a test's
# expected figure is worked by hand from these, not recomputed with the module's own values
ROUND = {"SAMPLE_US": 200.0, "VSE_STEP_US": 300.0, "WORKER_START_S": 7.0, "CAR_SETUP_S": 0.5,
         "CLIENT_START_S": 3.0, "FIGURE_S": 0.25, "NEW_CAR_S": 4.0}  # fmt: skip
# each family's step [µs] and cold build [s] at every tuning
ROUND_FAMILY = {"friction_only": (0.0, 0.5), "phased_regen": (0.0, 0.5), "sdre": (0.0, 5.0)}


@pytest.fixture
def round_costs(monkeypatch):
    from workbench.deploy import replay
    from workbench.search import fitting
    from workbench.studies import estimate

    for module in (estimate, fitting, replay):
        for name, value in ROUND.items():
            if hasattr(module, name):
                monkeypatch.setattr(module, name, value)
    for family, (step, build) in ROUND_FAMILY.items():
        costs = {"step_us": lambda _t, us=step: us, "build_s": lambda _t, s=build: s}
        monkeypatch.setitem(CONTROLLERS, family, dataclasses.replace(CONTROLLERS[family], **costs))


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
    assert measured.sample_us == {("friction_only", False, "open loop"): pytest.approx(100.0),
                                  ("sdre", False, "open loop"): pytest.approx(1000.0),
                                  ("sdre", True, "open loop"): pytest.approx(3000.0)}  # fmt: skip


def test_the_estimate_adds_the_measured_runs_the_builds_the_starts_and_the_figures(
    measured, tmp_path, round_costs
):
    """With the model's constants and the families' costs round (:data:`ROUND`), the estimate
    is the sum worked by hand below."""
    path = tmp_path / "study.yaml"
    path.write_text(textwrap.dedent(STUDY))
    specs = load_study(path).runs
    # 2 scenarios x (friction_only, SDRE Q1, SDRE Q2) x (truth, estimated): 12 runs
    assert len(specs) == 12
    # the runs [s], scenario a (400 samples) + b (200): friction_only measured at 100 µs,
    # estimated not measured: the model's 200 µs loop + 0 step + 300 µs VSE; SDRE measured at
    # 1000 µs, estimated at 3000 µs, two tunings each
    runs = 0.06 + 0.3 + 2 * 0.6 + 2 * 1.8
    # each configuration's 4 runs meet both workers: 2 builds of 0.5 s, 5 s and 5 s; one car,
    # built by both workers at 0.5 s
    builds = 2 * (0.5 + 5.0 + 5.0) + 2 * 0.5
    # 6 figures per scenario and one estimation figure per scenario: 14 at 0.25 s
    want = (runs + builds) / 2 + 7.0 + 3.0 + 14 * 0.25
    assert want == pytest.approx(27.08)
    assert estimated_wall_s(specs, 2, measured) == pytest.approx(want)
    assert run_s(next(s for s in specs if s.controller == "friction_only"
                      and s.information.uses_estimator and s.scenario.name == "a")) == (
        pytest.approx(0.2))  # fmt: skip
    # one run on one worker, which is the client's own: its run (400 x 100 µs), its build
    # and its car's (0.5 s each), no worker start, the client's 3 s, 6 figures at 0.25 s
    first = next(s for s in specs if s.controller == "friction_only" and s.scenario.name == "a"
                 and not s.information.uses_estimator)  # fmt: skip
    assert estimated_wall_s([first], 1, measured) == pytest.approx(0.04 + 1.0 + 3.0 + 1.5)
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


def test_a_run_timed_whole_costs_its_whole_time_without_its_builds(tmp_path):
    """The driver's steady solves, the metrics and the bound count; the car's and the
    controller's builds do not (they are estimated per worker), and their median is the
    measured car build; a driver's runs are a kind of their own."""
    folder = tmp_path / "earlier" / "runs"
    folder.mkdir(parents=True)
    for name, (whole, setup, build) in {"a": (3.0, 1.0, 0.5), "b": (2.5, 0.3, 0.2),
                                        "c": (2.0, 0.01, 0.0)}.items():  # fmt: skip
        row = {"controller": "sdre", "status": "ok", "wall_time_s": 1.0,
               "record": {"scenario": {"duration": 10.0}, "tuning": {},
                          "simulation": {"controller_rate_hz": 100.0}, "run_s": whole,
                          "setup_s": setup, "controller_build_s": build}}  # fmt: skip
        (folder / f"{name}.json").write_text(json.dumps(row))
    # a run stored before runs were timed whole (its simulation alone) is left out of its kind
    _stored(tmp_path / "earlier", "older", "sdre", "truth", 9.0, 10.0)
    measured = measured_costs([tmp_path / "earlier"])
    # per sample: (3 - 1.5), (2.5 - 0.5), (2 - 0.01) s over 1000 samples; the median 1.99 ms
    assert measured.sample_us[("sdre", False, "open loop")] == pytest.approx(1990.0)
    assert measured.setup_s == pytest.approx(0.65)  # 1.0 and 0.3; 0.01 s found it built
    assert measured.build_per_run_s == pytest.approx((1.5 + 0.5 + 0.01) / 3)
    driven = load_study(ROOT / "studies" / "standard.yaml").runs
    assert {run_kind(s)[2] for s in driven} == {"iso7975", "sine_with_dwell", "split_mu",
                                                 "friction_drop"}  # fmt: skip


def test_a_fit_whose_parameters_change_the_car_builds_it_for_every_candidate(tmp_path, round_costs):
    """The paper fit's free gear ratio makes every candidate a new car: each batch's
    candidates compile their car and controllers (the models' cold builds, or what this fit
    measured per run before), shared out over the workers; with the steering level alone free
    the car is the study's, built once per worker and batch."""
    from workbench.search.fit_load import load_fit
    from workbench.search.fitting import _batches, estimated_fit_s

    open_loop = {"sdre": 500.0, "friction_only": 100.0, "phased_regen": 150.0}
    measured = Measured({(f, False, "open loop"): us for f, us in open_loop.items()}, {}, 0.2)
    own = Measured({}, {}, 3.0, 2.0)  # this fit before: 2 s of builds per run
    loaded = load_fit(ROOT / "studies" / "fits" / "paper.yaml")
    batches = _batches(loaded)
    n = len(loaded.names)
    generations = -(-loaded.fit.optimiser.evaluations // loaded.fit.optimiser.population)
    # the start, its sensitivity (n candidates), the generations, the best, its sensitivity,
    # the whole study at both: each one batch
    assert len(batches) == 1 + 1 + generations + 1 + 1 + 2
    assert sum(k for k, _ in batches) == 1 + n + loaded.fit.optimiser.evaluations + 1 + n + 2
    # the client's start 3 s; per batch a worker start of 7 s and per candidate its runs and,
    # cold, a new car (4 s) and each configuration's build (5 s an SDRE, 0.5 s another)
    want = again = 3.0
    for candidates, specs in batches:
        configs = {(s.controller, json.dumps(s.tuning, sort_keys=True)) for s in specs}
        cold = 4.0 + sum(5.0 if family == "sdre" else 0.5 for family, _ in configs)
        runs = sum(run_s(s, measured) for s in specs)
        want += candidates * (runs + cold) / 2 + 7.0
        again += candidates * (runs + 2.0 * len(specs)) / 2 + 7.0
    assert estimated_fit_s(loaded, 2, measured) == pytest.approx(want)
    assert estimated_fit_s(loaded, 2, measured, own) == pytest.approx(again)
    data = yaml.safe_load((ROOT / "studies" / "fits" / "paper.yaml").read_text())
    data["study"] = str(ROOT / "studies" / "paper.yaml")
    data["parameters"] = {"steering": data["parameters"]["steering"]}  # the scenario's only
    (tmp_path / "steering.yaml").write_text(yaml.safe_dump(data))
    steering = load_fit(tmp_path / "steering.yaml")
    new_cars = sum(k for k, _ in _batches(steering)) * 4.0 / 2
    assert estimated_fit_s(steering, 2, measured) < want - new_cars


def test_the_c_column_costs_what_this_machine_measured_for_it(tmp_path, monkeypatch, round_costs):
    """A family's replays cost their measured build (where the cache has not got its
    package) and replay cost per sample, read from an earlier study's c_replay.json."""
    from workbench.deploy import replay

    monkeypatch.setenv("REGEN_WORKBENCH_CACHE", str(tmp_path / "cache"))  # no package built
    earlier = tmp_path / "earlier"
    earlier.mkdir()
    rows = [{"controller": "sdre", "samples": 1000, "build_s": 12.0, "replay_s": 0.03},
            {"controller": "sdre", "samples": 1000, "build_s": 0.2, "replay_s": 0.06}]  # fmt: skip
    (earlier / "c_replay.json").write_text(json.dumps({"repeats": 3, "replayed": rows}))
    c = replay.measured_replays([earlier])
    assert c == {"sdre": {"build_s": 12.0, "sample_us": pytest.approx(15.0)}}  # 10 and 20 µs
    path = tmp_path / "study.yaml"
    path.write_text(textwrap.dedent(STUDY))
    specs = load_study(path).runs
    measured = Measured({("sdre", False, "open loop"): 500.0}, {}, None)
    chosen = replay.replayed_runs(specs)
    assert [(s.tuning_name, s.scenario.name, s.information_name) for s in chosen] == [
        ("Q1", "a", "truth"),
        ("Q2", "a", "truth"),
    ]  # a and b brake alike: the first
    # per replayed run: its package's measured build (12 s), its run at the measured 500 µs a
    # sample (400 samples), the SDRE's build in both processes (5 s each) and a car (0.5 s)
    prepare = sum(12.0 + run_s(s, measured) + 2 * 5.0 + 0.5 for s in chosen)
    assert prepare == pytest.approx(2 * 22.7)
    # the builds and recordings share the workers with the runs (whose start they pay), the
    # two replays take a core each where there are two
    one = replay.REPEATS * 400 * 15.0e-6
    replays = max(2 * one / min(replay.replay_cores(2), 2), one)
    want = prepare / 2 + replays
    assert replay.estimated_replay_s(specs, 2, measured, [earlier]) == pytest.approx(want)
    # with no run to do, the workers start for the C column alone
    alone = replay.estimated_replay_s(specs, 2, measured, [earlier], runs_beside=False)
    assert alone == pytest.approx(want + 7.0)


def test_a_run_driven_in_a_way_not_yet_measured_costs_its_family_s_dearest_measured_kind():
    """An NMPC costs ~10x more per sample in a sine with dwell than in the paper's turn
    (measured); a split-mu run, never measured, is estimated at the dearer of the two."""
    specs = load_study(ROOT / "studies" / "standard.yaml").runs
    split = next(s for s in specs if s.controller == "nmpc" and run_kind(s)[2] == "split_mu")
    measured = Measured({("nmpc", False, "open loop"): 2500.0,
                         ("nmpc", False, "sine_with_dwell"): 21000.0}, {})  # fmt: skip
    steps = split.scenario.duration * split.simulation.controller_rate_hz
    assert run_s(split, measured) == pytest.approx(steps * 21000e-6)
    assert run_s(split, Measured({}, {})) == pytest.approx(run_s(split))  # the model's
