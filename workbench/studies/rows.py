"""A run's summary row: the study's labels for it, its metrics, the standard's outputs and
verdict, its clairvoyant bound; and the columns of ``summary.csv``."""

from __future__ import annotations

import math

import pandas as pd

from models.build import CarModel
from workbench.sim.metrics import (
    DEFINITIONS,
    WHEEL_METRICS,
    braking_split_metrics,
    run_metrics,
    stopping_metrics,
    wheel_metrics,
)
from workbench.sim.simulator import RunResult
from workbench.studies.bound import energy_bound
from workbench.studies.load import RunSpec

INFORMATION_COLUMNS = ["information", "info_state", "info_mu", "mu_believed", "controller_params",
                       "seed"]  # fmt: skip


PROVENANCE_COLUMNS = ["params", "params_sha256"]  # the car's label and its content's digest


SUMMARY_COLUMNS = [
    "run_id", "study", "scenario", "controller", "tuning", "mu", "decel_cmd", "status", "reason",
    *INFORMATION_COLUMNS, *PROVENANCE_COLUMNS, *DEFINITIONS,
    *(name for name in WHEEL_METRICS if name not in DEFINITIONS),
]  # fmt: skip


TIMING_COLUMNS = ["solve_time_median_us", "solve_time_p99_us", "solve_time_max_us", "wall_time_s"]


BOUND_COLUMNS = ["energy_bound_J", "energy_pct_of_bound"]  # studies with ``bound: true``


def labelled_row(spec: RunSpec, status: str, reason: str) -> dict[str, object]:
    """The run's labels as ``spec``'s study names them, with its ``status`` and ``reason``."""
    return {
        "run_id": spec.run_id,
        "study": spec.study,
        "scenario": spec.scenario.name,
        "controller": spec.controller,
        "tuning": spec.tuning_name,
        "mu": spec.scenario.mu,
        "decel_cmd": spec.scenario.braking.decel,
        "status": status,
        "reason": reason,
        "information": spec.information_name,
        "info_state": spec.information.state,
        "info_mu": spec.information.mu,
        "mu_believed": spec.information.mu_known(spec.scenario.mu)
        if spec.information.mu == "believed"
        else math.nan,
        "controller_params": spec.information.controller_params or "",
        "seed": spec.seed,
        "params": spec.params_label,
        "params_sha256": spec.params_sha256[:16],
    }


def standard_columns(
    spec: RunSpec, car: CarModel, trace: pd.DataFrame, status: str
) -> dict[str, object]:
    """The manoeuvre's standard outputs and verdict: "pass", "fail" (a spin-out fails where
    the standard has limits), or "" where the standard has none, the run is "-style" or it
    ended early for another reason."""
    manoeuvre = spec.scenario.manoeuvre
    if manoeuvre is None:
        return {}
    try:
        outputs = manoeuvre.outputs(trace, car.params.vehicle)
    except (ValueError, IndexError):  # a run that ended before the standard's windows
        outputs = {}
    verdict = ""
    if manoeuvre.judged and trace["t"].iloc[-1] < spec.scenario.duration - 1e-6:
        verdict = "fail" if status == "spin-out" else ""
    elif manoeuvre.judged:
        verdict = "pass" if manoeuvre.verdict(outputs) else "fail"
    labels: dict[str, object] = {
        "manoeuvre": manoeuvre.kind,
        "standard": manoeuvre.standard,
        "verdict": verdict,
    }
    return labels | outputs


def failed_row(spec: RunSpec, reason: str) -> dict[str, object]:
    """The row of a run that could not be carried out: its labels and NaN metrics."""
    return labelled_row(spec, "failed", reason) | {name: math.nan for name in DEFINITIONS}


def bound_columns(car, trace, braking_start, spec, metrics) -> dict[str, float]:
    """The run's clairvoyant bound at its own deviation and speed profile (NaN where there is
    no braking phase or ipopt did not converge: the run's own results stand)."""
    missing = {name: math.nan for name in BOUND_COLUMNS}
    if trace["t"].iloc[-1] <= braking_start or not math.isfinite(metrics["max_deviation_m"]):
        return missing
    budget = metrics["max_deviation_m"]
    try:
        bound = energy_bound(car, trace, braking_start, spec.scenario.mu, budget)
    except RuntimeError:  # CasADi / ipopt errors
        return missing
    if bound.status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        return missing
    share = 100.0 * metrics["recuperated_energy_J"] / bound.energy_J if bound.energy_J else math.nan
    return {"energy_bound_J": bound.energy_J, "energy_pct_of_bound": share}


def evaluated_row(
    spec: RunSpec, car: CarModel, driver, result: RunResult, trace: pd.DataFrame
) -> dict[str, object]:
    """The simulated run's summary row."""
    metrics = run_metrics(trace, driver.braking_start, spec.simulation.sample_time)
    metrics |= braking_split_metrics(trace, metrics["braking_energy_J"], car.params)
    metrics |= wheel_metrics(trace, spec.simulation.sample_time)
    stopped = result.reason.startswith("stopped")
    metrics |= stopping_metrics(trace, driver.braking_start, stopped, car.params.vehicle.g)
    row = labelled_row(spec, result.status, result.reason) | metrics
    row |= standard_columns(spec, car, trace, result.status)
    if spec.bound and result.status == "ok":
        row |= bound_columns(car, trace, driver.braking_start, spec, metrics)
    return row | {"wall_time_s": result.wall_time_s}
