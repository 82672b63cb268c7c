"""``workbench tune``: finds a known best within a budget, writes tunings an ordinary study
reruns exactly, stands beside a frontier no run beats, resumes a killed tune to the same
result, and refuses bad tune files with one paragraph and nothing written."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from controllers.registry import CONTROLLERS
from workbench.search.candidates import BatchRunner
from workbench.search.frontier import frontier
from workbench.search.tune import (
    best_at,
    evaluations_per_family,
    objective,
    run_tune,
    tuned_tunings,
)
from workbench.search.tune_file import TuneError, load_tune
from workbench.studies.load import load_study
from workbench.studies.runner import run_all

SCENARIO = """\
  - name: firm
    speed_kmh: 80
    mu: 0.3
    steering: {t_start: 0.3, ramp_s: 0.5, lateral_accel_fraction: 0.6}
    braking: {t_start: 1.5, ramp_s: 0.3, decel: 1.5}
    duration: 4.0
"""

TUNE = f"""\
name: known
scenarios:
{SCENARIO}budgets: [0.5, 0.8]
families:
  two_stage:
    start: {{preset: stability}}
    free: {{Q_r: {{bounds: [100.0, 100000.0]}}}}
baselines: []
search: {{population: 5, generations: 4, seed: 2}}
"""

CLI = [sys.executable, "-c", "from workbench.cli import app; app()"]


def _file(folder, text=TUNE):
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "tune.yaml"
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture(scope="module")
def known(tmp_path_factory):
    """A one-knob tune (the two-stage LQR's yaw-rate weight on one short scenario) and a fine
    grid of the same knob, run as ordinary runs."""
    folder = tmp_path_factory.mktemp("known")
    loaded = load_tune(_file(folder))
    batch = BatchRunner(folder / "out" / "evaluations", jobs=2)
    result = run_tune(loaded, batch)
    grid = np.geomspace(100.0, 1e5, 19)  # steps of 47 %
    rows = batch([loaded.specs("two_stage", {"Q_r": float(q)}, f"grid_{i}") for i, q in
                  enumerate(grid)])  # fmt: skip
    energy = np.array([float(r.recuperated_energy_J.iloc[0]) for r in rows])
    deviation = np.array([float(r.max_deviation_m.iloc[0]) for r in rows])
    edge = frontier(loaded, folder / "out" / "evaluations" / "runs", folder / "out" / "frontier")
    return loaded, result, grid, energy, deviation, edge, folder


@pytest.mark.slow  # ~2.5 min: 41 evaluations, a grid of 19 (each a new tuning), 2 frontier OCPs
def test_the_tune_finds_the_grids_best_within_each_budget(known):
    """The yaw-rate weight lowers the deviation monotonically here, while the energy peaks
    inside the range (Q_r ~ 300, 1.0 m): both budgets bind, so each best lies on its budget;
    the tune's best keeps the budget and recovers at least 99 % of the best grid point that
    keeps it (and the grid's least-weight point breaks both)."""
    loaded, result, _, energy, deviation, _, _ = known
    assert deviation[0] > max(loaded.tune.budgets)  # the budgets bind
    for budget in loaded.tune.budgets:
        grid_best = energy[deviation <= budget].max()
        best, feasible = best_at(result.points["two_stage"], budget)
        assert feasible and best is not None and best.worst_deviation_m <= budget
        assert best.energy_J >= 0.99 * grid_best, (budget, best.energy_J, grid_best)
        assert objective(best, budget) < 0.0
    # the start, then per budget 4 generations of 5 and 3 bisections
    assert len(result.points["two_stage"]) == evaluations_per_family(loaded) == 1 + 2 * (4 * 5 + 3)


@pytest.mark.slow
def test_a_tuned_tuning_run_by_an_ordinary_study_reproduces_the_tunes_metrics(known, tmp_path):
    """tuned_tunings.yaml's values, given to a study's tunings verbatim, make the same runs
    (run ids) and, run afresh, the same metrics."""
    loaded, result, *_ = known
    tunings = tuned_tunings(loaded, result)
    text = yaml.safe_dump(tunings["two_stage"])
    study = "name: again\nscenarios:\n" + SCENARIO
    study += "controllers:\n  - name: two_stage\n    tunings:\n"
    study += textwrap.indent(text, "      ")
    (tmp_path / "again.yaml").write_text(study)
    runs = load_study(tmp_path / "again.yaml").runs
    summary = run_all(runs, tmp_path / "out", jobs=1)
    for budget, (_, row) in zip(loaded.tune.budgets, summary.iterrows(), strict=True):
        best, _ = best_at(result.points["two_stage"], budget)
        assert best is not None
        assert row.run_id == best.run_ids["firm"]
        assert row.recuperated_energy_J == best.energy["firm"]
        assert row.max_deviation_m == best.deviation["firm"]


# measured: the largest excess of an evaluated point over the frontier at its budget here is
# 0.0 % (the frontier holds the friction-only run's speed profile; the reduced model has no
# actuator lag): the tolerance leaves 1 % for the model's differences
FRONTIER_TOLERANCE = 0.01


@pytest.mark.slow
def test_the_frontier_bounds_every_evaluated_point_and_grows_with_the_budget(known):
    loaded, result, _, energy, deviation, edge, _ = known
    assert set(edge.status) == {"Solve_Succeeded"}
    bounds = edge.sort_values("budget_m").energy_bound_J.to_numpy()
    assert np.all(np.diff(bounds) > 0.0)
    for budget, bound in zip(sorted(loaded.tune.budgets), bounds, strict=True):
        inside = [p.energy_J for p in result.points["two_stage"] if p.within(budget)]
        inside += list(energy[deviation <= budget])
        assert max(inside) <= (1.0 + FRONTIER_TOLERANCE) * bound, (budget, max(inside), bound)


SHORT = TUNE.replace("generations: 4", "generations: 1").replace("[0.5, 0.8]", "[0.8]")


def _tune_cli(path, out):
    return [*CLI, "tune", str(path), "--out", str(out), "--jobs", "1"]


@pytest.mark.slow  # ~1.5 min: the tune twice
def test_a_killed_tune_resumes_to_the_uninterrupted_result(tmp_path):
    """Killed (SIGKILL) during its search, the tune run again ends with the tuned.csv,
    evaluations.csv and tuned_tunings.yaml of a tune never interrupted, byte for byte."""
    path = _file(tmp_path / "files", SHORT)
    whole = subprocess.run(_tune_cli(path, tmp_path / "whole"), capture_output=True, text=True)
    assert whole.returncode == 0, whole.stderr
    out = tmp_path / "killed"
    proc = subprocess.Popen(_tune_cli(path, out), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / "evaluations" / "runs").glob("*.json"))) < 4:
        time.sleep(0.1)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (out / "tuned.csv").exists()  # killed during the search
    resumed = subprocess.run(_tune_cli(path, out), capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    for name in ("tuned.csv", "evaluations.csv", "tuned_tunings.yaml", "frontier.csv"):
        assert (out / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name


BAD = {
    "an unknown family": ("  two_stage:\n    start", "  two_stagex:\n    start", "'families'"),
    "a budget of zero": ("[0.5, 0.8]", "[0.0, 0.8]", "must be > 0 m"),
    "a negative budget": ("[0.5, 0.8]", "[-1.0, 0.8]", "'budgets'"),
    "a knob outside the family's tuning space": (
        "Q_r: {bounds", "R_Mz: {bounds", "'families.two_stage.free.R_Mz'",
    ),
    "bounds with lower > upper": ("[100.0, 100000.0]", "[1000.0, 100.0]",
                                  "lower bound must be below"),
    "bounds beyond the tuning space": ("[100.0, 100000.0]", "[100.0, 1e6]", "outside the family"),
    "a family with nothing to tune": ("  two_stage:\n    start: {preset: stability}\n    free: "
                                      "{Q_r: {bounds: [100.0, 100000.0]}}", "  phased_regen: {}",
                                      "no tuning space"),
    "no training scenarios": ("scenarios:\n", "scenarioz:\n", "scenarioz"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_tune_file_gets_one_paragraph_naming_the_key_and_nothing_is_written(tmp_path, case):
    old, new, named = BAD[case]
    assert old in TUNE
    path = _file(tmp_path, TUNE.replace(old, new))
    with pytest.raises(TuneError) as caught:
        load_tune(path)
    assert named in str(caught.value) and "\n" not in str(caught.value)
    out = tmp_path / "out"
    done = subprocess.run(_tune_cli(path, out), capture_output=True, text=True)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert named in " ".join(done.stderr.split())
    assert not out.exists()


def test_every_tunable_family_declares_a_valid_space_with_reasons():
    """Each knob names a numeric field of the family's tuning, its default lies inside its
    bounds and it says why its range; the bounds' corners are valid tunings."""
    from models.config_file import get_path

    tunable = [spec for spec in CONTROLLERS.values() if spec.space]
    assert {spec.name for spec in tunable} == {"sdre", "two_stage", "nmpc"}
    for spec in tunable:
        default = spec.tuning().model_dump(mode="json")
        for knob in spec.space:
            found, value = get_path(default, knob.path.split("."))
            assert found and isinstance(value, int | float), (spec.name, knob.path)
            lo, hi = knob.bounds
            assert lo <= value <= hi and knob.why, (spec.name, knob.path)
            for corner in (0.0, 1.0):
                assert math.isclose(knob.to_unit(knob.from_unit(corner)), corner, abs_tol=1e-9)


def test_the_exact_penalty_ranks_every_point_within_the_budget_above_every_point_beyond():
    """A feasible point of any energy scores below an infeasible one of any violation, the
    infeasible ones by their violation, a failed one worst."""
    from workbench.search.tune import FAILED, Point

    def point(energy, deviation, reason=""):
        return Point("sdre", {}, {}, {"a": energy}, {"a": deviation}, {"a": "x"}, reason)

    budget = 1.0
    scores = [objective(point(e, d), budget) for e, d in
              [(0.0, 0.99), (3e5, 1.0), (9e5, 1.01), (9e5, 3.0)]]  # fmt: skip
    assert scores[1] < scores[0] < scores[2] < scores[3]
    assert objective(point(math.nan, math.nan, "failed"), budget) == FAILED > scores[3]


def test_the_shipped_tune_file_loads_and_every_family_gets_the_same_effort():
    from workbench.search.tune import planned_runs

    loaded = load_tune("studies/tune/paper.yaml")
    assert loaded.scenarios == ["s1_decel_0.58", "s2_decel_1.18", "s3_decel_1.72"]
    assert loaded.tune.budgets == [0.5, 1.0, 2.0]
    assert set(loaded.knobs) == {"sdre", "two_stage", "nmpc"}
    assert evaluations_per_family(loaded) == 82
    assert planned_runs(loaded) == len(loaded.training.runs) + 3 * 81 * 3
    compare = {r.run_id for r in load_study("studies/compare.yaml").runs}
    assert {r.run_id for r in loaded.training.runs} <= compare  # the hand-picked are compare's
    frame = pd.DataFrame([{"c": r.controller, "t": r.tuning_name} for r in loaded.training.runs])
    assert set(frame.c) == {"friction_only", "phased_regen", "sdre", "two_stage", "nmpc"}


def test_the_docs_tune_file_example_is_a_valid_tune_file():
    import re

    from workbench.search.tune_file import Tune

    text = (Path(__file__).resolve().parents[1] / "docs" / "tuning.md").read_text()
    block = re.findall(r"```yaml\n(.*?)```", text, flags=re.S)[0]
    tune = Tune.model_validate(yaml.safe_load(block))
    assert tune.budgets == [0.5, 1.0, 2.0] and tune.held_out[1].seeds == [1]
    assert tune.families["two_stage"].free is not None
    assert set(tune.families["two_stage"].free) == {"Q_r", "max_yaw_moment"}


REFERENCE = Path(__file__).resolve().parents[1] / "results" / "reference"


@pytest.mark.parametrize("name", sorted(p.name for p in REFERENCE.glob("tune_*")))
def test_the_reference_tunes_tunings_make_the_runs_their_tables_name(name, tmp_path):
    """The committed tuned_tunings.yaml, given to a study's tunings verbatim on the training
    scenarios, makes exactly the runs (run ids) that the committed tuned.csv reports, and the
    table keeps every budget's best within its budget where it says it does."""
    folder = REFERENCE / name
    tuned = pd.read_csv(folder / "tuned.csv")
    tunings = yaml.safe_load((folder / "tuned_tunings.yaml").read_text())
    source = yaml.safe_load((Path(__file__).resolve().parents[1] / "studies" / "compare.yaml")
                            .read_text())  # fmt: skip
    # the committed tune tables were computed on the paper's one actuator lag (at b59e325,
    # before the brake system's layer became the default; the tuning issue recomputes them)
    study = {"name": "again", "scenarios": source["scenarios"],
             "simulation": {"actuator_tau_s": 0.1},
             "controllers": [{"name": f, "tunings": t} for f, t in tunings.items()]}  # fmt: skip
    (tmp_path / "again.yaml").write_text(yaml.safe_dump(study))
    ids = {(r.controller, r.tuning_name, r.scenario.name): r.run_id
           for r in load_study(tmp_path / "again.yaml").runs}  # fmt: skip
    rows = tuned[tuned.family.isin(list(tunings))]
    assert len(rows) > 0
    for _, row in rows.iterrows():
        assert ids[(row.family, row.tuning, row.scenario)] == row.run_id
    kept = tuned[tuned.feasible.astype(bool)]
    assert (kept.max_deviation_m <= kept.budget_m).all()
