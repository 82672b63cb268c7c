"""The clairvoyant frontier of a tune: for each training scenario and deviation budget, the most
electrical energy any controller could recover while delivering the commanded deceleration
with the path deviation within the budget (:func:`workbench.studies.bound.energy_bound`, one
ipopt problem each on the shared reduced model).

The problem holds a speed profile: the friction-only baseline's, the run that delivers the
driver's command with no regeneration to trade against it. A tuned run's own speed profile
differs from it by its deceleration tracking, and the bound's model from the plant by what the
reduced model leaves out (actuator lag, the wheels' slip dynamics); the tune's test measures
the margin by which a tuned point can exceed the frontier. Each solved point is kept in
``frontier/<key>.json`` (content addressed), so a resumed tune solves only what is missing.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from models.build import CarModel, build_model
from workbench.files import atomic_path, digest
from workbench.search.tune_file import FRONTIER_PROFILE, LoadedTune
from workbench.sim.scenarios import resolve_driver
from workbench.studies.bound import energy_bound
from workbench.studies.load import PACKAGE_VERSION
from workbench.studies.store import read_time_series

FRONTIER_COLUMNS = ["scenario", "budget_m", "energy_bound_J", "status", "profile_run_id"]
SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def frontier(loaded: LoadedTune, runs_dir: Path, out_dir: Path) -> pd.DataFrame:
    """``frontier.csv``'s rows: every training scenario x budget, from the friction-only runs'
    time series in ``runs_dir`` (NaN energy where ipopt did not solve; its status says why)."""
    records = []
    for run in loaded.runs(FRONTIER_PROFILE, "default"):
        car: CarModel | None = None
        trace = pd.DataFrame()
        for budget in loaded.tune.budgets:
            key = digest({"run": run.run_id, "budget": budget, "package": PACKAGE_VERSION})[:16]
            path = out_dir / f"{key}.json"
            if path.is_file():
                record = json.loads(path.read_text())
            else:
                if car is None:
                    car = build_model(run.params)
                    trace = read_time_series(runs_dir, run.run_id)
                braking_start = resolve_driver(car, run.scenario).braking_start
                bound = energy_bound(car, trace, braking_start, run.scenario.mu, budget)
                energy = bound.energy_J if bound.status in SOLVED else float("nan")
                record = {"scenario": run.scenario.name, "budget_m": budget,
                          "energy_bound_J": energy, "status": bound.status,
                          "profile_run_id": run.run_id}  # fmt: skip
                with atomic_path(path) as tmp:
                    tmp.write_text(json.dumps(record) + "\n")
            records.append(record | {"scenario": run.scenario.name})
    return pd.DataFrame(records, columns=FRONTIER_COLUMNS)
