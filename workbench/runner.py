"""Running a study's runs, in parallel worker processes, and writing their results atomically.

Each worker rebuilds the model, the closed loop and the controller from the run's configuration
(nothing CasADi crosses a process boundary) and keeps the model and closed loop for its next
runs. Every file is written under a temporary name and renamed, so an interrupted study never
leaves a half-written file. A run that fails, for whatever reason, is a ``failed`` row with its
reason; the others carry on.
"""

from __future__ import annotations

import math
import multiprocessing
import traceback
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import pandas as pd

from controllers.registry import CONTROLLERS
from models.build import CarModel, build_model
from models.parameters import load_params
from workbench.files import atomic_path
from workbench.metrics import DEFINITIONS, run_metrics, with_deviation
from workbench.scenarios import resolve_driver
from workbench.simulator import SimulationSettings, Simulator
from workbench.study import RunSpec

SUMMARY_COLUMNS = [
    "run_id", "study", "scenario", "controller", "tuning", "mu", "decel_cmd", "status", "reason",
    *DEFINITIONS,
]  # fmt: skip
TIMING_COLUMNS = ["solve_time_median_us", "solve_time_p99_us", "solve_time_max_us", "wall_time_s"]

_WORKER_CACHE: dict[tuple[str | None, str], tuple[CarModel, Simulator]] = {}


def _simulator(params_path: str | None, settings: SimulationSettings) -> tuple[CarModel, Simulator]:
    key = (params_path, settings.model_dump_json())
    if key not in _WORKER_CACHE:
        car = build_model(load_params(params_path))
        _WORKER_CACHE[key] = (car, Simulator(car, settings))
    return _WORKER_CACHE[key]


def _row(spec: RunSpec, status: str, reason: str) -> dict[str, object]:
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
    }


def _failed_row(spec: RunSpec, reason: str) -> dict[str, object]:
    return _row(spec, "failed", reason) | {name: math.nan for name in DEFINITIONS}


def execute(spec: RunSpec, runs_dir: Path) -> dict[str, object]:
    """Run one spec; write ``runs_dir/<run_id>.parquet``; return its summary row."""
    try:
        car, simulator = _simulator(spec.params_path, spec.simulation)
        driver = resolve_driver(car, spec.scenario)
        controller_spec = CONTROLLERS[spec.controller]
        controller = controller_spec.build(car, controller_spec.tuning.model_validate(spec.tuning))
        result = simulator.run(driver, controller)
    except Exception as exc:  # a broken run is a failed row, not a broken study
        reason = f"{type(exc).__name__}: {exc}"
        last = traceback.extract_tb(exc.__traceback__)[-1]
        return _failed_row(spec, f"{reason} ({Path(last.filename).name}:{last.lineno})")
    trace = with_deviation(result.trace, spec.simulation.sample_time)
    trace["controller_status"] = [
        *result.controller_status,
        *[""] * (len(trace) - len(result.controller_status)),
    ]
    with atomic_path(runs_dir / f"{spec.run_id}.parquet") as tmp:
        trace.to_parquet(tmp, index=False)
    metrics = run_metrics(trace, driver.braking_start, spec.simulation.sample_time)
    return _row(spec, result.status, result.reason) | metrics | {"wall_time_s": result.wall_time_s}


def _results(specs: list[RunSpec], runs_dir: Path, jobs: int) -> Iterator[tuple[int, dict]]:
    """(index, summary row) for every spec, in completion order."""
    if jobs <= 1:
        for i, spec in enumerate(specs):
            yield i, execute(spec, runs_dir)
        return
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = {pool.submit(execute, spec, runs_dir): i for i, spec in enumerate(specs)}
        for future in as_completed(futures):
            i = futures[future]
            try:
                yield i, future.result()
            except Exception as exc:  # the worker process itself died
                yield i, _failed_row(specs[i], f"worker failed: {type(exc).__name__}: {exc}")


def run_all(
    specs: list[RunSpec], out_dir: Path, jobs: int, on_done: Callable[[dict], None] | None = None
) -> pd.DataFrame:
    """Run every spec (``jobs`` processes; 1 runs in this process); write ``summary.csv``."""
    runs_dir = out_dir / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, object] | None] = [None] * len(specs)
    for i, row in _results(specs, runs_dir, jobs):
        rows[i] = row
        if on_done:
            on_done(row)
    summary = pd.DataFrame(rows, columns=SUMMARY_COLUMNS)
    write_summary(summary, out_dir)
    return summary


def write_summary(summary: pd.DataFrame, out_dir: Path) -> None:
    with atomic_path(out_dir / "summary.csv") as tmp:
        summary.to_csv(tmp, index=False)
