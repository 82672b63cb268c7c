"""Running a study's runs, in parallel worker processes, and writing their results atomically.

Each worker rebuilds the model, the closed loop and the controller from the run's configuration
(nothing CasADi crosses a process boundary; the car travels as content, never as a file path)
and keeps the model and closed loop for its next runs. A local worker writes its run's files; a
Dask worker hands the run back (:class:`Outcome`) and the client writes it. Every file is
written under a temporary name and renamed, so an interrupted study never leaves a
half-written file. A run that fails, for whatever reason, is a ``failed`` row with its
reason; the others carry on.

Runs are content addressed (:attr:`workbench.studies.load.RunSpec.run_id`): a run's time series
``runs/<run_id>.parquet`` and then its summary row ``runs/<run_id>.json`` land when it ends, so
running a study again runs only what has no row yet (a killed study loses the runs in flight),
and ``summary.csv`` / ``summary.parquet`` are rebuilt from the rows of the study's runs.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import multiprocessing
import os
import sys
import tempfile
import time
import traceback
from collections import Counter, OrderedDict
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar

import numpy as np
import pandas as pd

from controllers.base import Controller
from controllers.registry import CONTROLLERS
from models.build import CarModel, build_model
from models.parameters import ModelParams, load_sensors
from workbench.files import atomic_path
from workbench.sim.information import InformationChain
from workbench.sim.manoeuvres import STANDARD_COLUMNS
from workbench.sim.metrics import (
    DEFINITIONS,
    WHEEL_METRICS,
    braking_split_metrics,
    run_metrics,
    stopping_metrics,
    wheel_metrics,
    with_deviation,
)
from workbench.sim.scenarios import Driver, resolve_driver
from workbench.sim.simulator import RunResult, Simulator
from workbench.studies.bound import energy_bound
from workbench.studies.load import RunSpec
from workbench.studies.record import run_record
from workbench.studies.store import (
    SET_ASIDE,
    TRACE_DIGEST,
    BrokenRunError,
    read_row,
    set_aside,
    write_row,
    write_time_series,
)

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

# a worker's caches, keyed by content (the parameters' digest), never by a file; the least
# recently used entries go past CACHE_SIZE (a fit's every candidate may be a new car)
CACHE_SIZE = 16
T = TypeVar("T")
_WORKER_CACHE: OrderedDict[tuple[str, str], tuple[CarModel, Simulator]] = OrderedDict()
_CARS: OrderedDict[str, CarModel] = OrderedDict()
_CHAINS: OrderedDict[str, InformationChain] = OrderedDict()
_CONTROLLERS: OrderedDict[str, Controller] = OrderedDict()


def _cached(cache: OrderedDict[Any, T], key: Any, build: Callable[[], T]) -> T:
    """``cache[key]``, built by ``build`` if absent (the oldest entry beyond CACHE_SIZE goes)."""
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    value = cache[key] = build()
    if len(cache) > CACHE_SIZE:
        cache.popitem(last=False)
    return value


def _car(params: ModelParams, sha256: str) -> CarModel:
    return _cached(_CARS, sha256, lambda: build_model(params))


def car_key(spec: RunSpec) -> str:
    """A worker's closed-loop cache key (:func:`_simulator`): the car, the settings, the plant
    FMU and its map."""
    plant = f"{spec.plant.sha256}{spec.plant.map.model_dump_json()}" if spec.plant else ""
    return spec.params_sha256 + spec.simulation.model_dump_json() + plant


def _simulator(spec: RunSpec) -> tuple[CarModel, Simulator]:
    def build() -> tuple[CarModel, Simulator]:
        car = _car(spec.params, spec.params_sha256)
        return car, Simulator(car, spec.simulation, spec.plant)

    return _cached(_WORKER_CACHE, car_key(spec), build)


def ecu_model(spec: RunSpec) -> CarModel:
    """The ECU's own model: the plant's unless the condition names controller_params."""
    if spec.controller_params is not None and spec.controller_params_sha256 is not None:
        return _car(spec.controller_params, spec.controller_params_sha256)
    return _car(spec.params, spec.params_sha256)


def _chain(spec: RunSpec) -> InformationChain:
    """The run's sensors, VSE and supervisor (built once per worker and condition)."""
    sensors = spec.sensors or load_sensors()
    parts = (spec.information, sensors, spec.estimator, spec.simulation)
    ecu = spec.controller_params_sha256 or spec.params_sha256
    key = "|".join([ecu, *(part.model_dump_json() for part in parts)])
    return _cached(_CHAINS, key, lambda: InformationChain(
        spec.information, ecu_model(spec), sensors, spec.estimator, spec.simulation.sample_time
    ))  # fmt: skip


def study_controller(spec: RunSpec) -> Controller:
    """The run's controller, built once per worker, family, tuning and ECU model (an NMPC's
    solver takes ~1.5 s to build, a two-stage's gain schedule ~0.1 s); the simulator resets
    it at the start of every run, which makes it a new one's equal (tested)."""
    family = CONTROLLERS[spec.controller]
    tuning = family.tuning.model_validate(spec.tuning)
    ecu = spec.controller_params_sha256 or spec.params_sha256
    key = "|".join([spec.controller, ecu, tuning.model_dump_json()])
    return _cached(_CONTROLLERS, key, lambda: family.build(ecu_model(spec), tuning))


def simulate(spec: RunSpec, controller: Controller, driver: Driver | None = None) -> RunResult:
    """``spec``'s run with ``controller`` (the run's, or one standing in for it: a recorder),
    on the worker's car, closed loop and information chain, driven by ``driver`` (default:
    the scenario's, resolved here: a manoeuvre's steady solves); the solvers' own printing
    silenced."""
    car, simulator = _simulator(spec)
    driver = driver if driver is not None else resolve_driver(car, spec.scenario)
    with native_stdout_silenced():
        return simulator.run(driver, controller, information=_chain(spec), seed=spec.seed)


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


def _standard_columns(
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


def _failed_row(spec: RunSpec, reason: str) -> dict[str, object]:
    return _row(spec, "failed", reason) | {name: math.nan for name in DEFINITIONS}


@contextlib.contextmanager
def native_stdout_silenced():
    """File descriptor 1 to /dev/null: OSQP's C code prints "Polishing not needed" at every
    solve even with verbose off (hundreds of lines a run, and it would corrupt ``--json``)."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), 1)
        try:
            yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)


def finished_row(spec: RunSpec, runs_dir: Path) -> dict[str, object] | None:
    """The stored summary row of a run that has ended, under ``spec``'s labels (None where it
    has none); :class:`~workbench.studies.store.BrokenRunError` where it does not read back
    whole."""
    row = read_row(runs_dir, spec.run_id)
    if row is None:
        return None
    # the labels are the study's, not the run's: the same run may be in another study
    return row | _row(spec, str(row["status"]), str(row["reason"]))


def set_aside_broken(specs: Iterable[RunSpec], runs_dir: Path) -> list[str]:
    """Set aside (:func:`~workbench.studies.store.set_aside`) every stored run of ``specs``
    that does not read back whole, so that it runs again; one line each saying which file
    and why."""
    lines = []
    for run_id in dict.fromkeys(spec.run_id for spec in specs):
        try:
            read_row(runs_dir, run_id)
        except BrokenRunError as exc:
            set_aside(runs_dir, run_id)
            lines.append(f"{exc}: set aside in {runs_dir / SET_ASIDE}, the run runs again")
    return lines


def _bound_columns(car, trace, braking_start, spec, metrics) -> dict[str, float]:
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


@dataclass(frozen=True)
class Outcome:
    """What a run produced, nothing written yet: its summary row, its record and its time
    series (None where the simulation did not end). A Dask worker hands it back to the
    client, which writes it (:func:`store`)."""

    row: dict[str, object]
    record: dict[str, object]
    trace: pd.DataFrame | None = None


def _reason(exc: Exception) -> str:
    last = traceback.extract_tb(exc.__traceback__)[-1]
    return f"{type(exc).__name__}: {exc} ({Path(last.filename).name}:{last.lineno})"


def outcome(spec: RunSpec) -> Outcome:
    """Run one spec, from its content alone (no file is read or written). Any error, in the
    simulation or in what follows it (metrics, the bound), makes the run a failed row with the
    error and where it arose; a time series made before it stays."""
    simulated = False
    record: dict[str, object] = {"run_id": spec.run_id}
    trace = None
    try:
        began = time.perf_counter()
        car = _simulator(spec)[0]
        setup = time.perf_counter() - began
        record = run_record(spec, car.params, spec.controller_params)
        driver = resolve_driver(car, spec.scenario)
        started = time.perf_counter()
        controller = study_controller(spec)
        # what building the car, its closed loop and the controller cost this worker (0 where
        # it had them), and the whole run: the estimate's calibration (measured_costs)
        record["setup_s"] = setup
        record["controller_build_s"] = time.perf_counter() - started
        result = simulate(spec, controller, driver)
        simulated = True
        trace = _time_series(spec, result)
        row = _evaluated(spec, car, driver, result, trace)
        record["run_s"] = time.perf_counter() - began
        return Outcome(row, record, trace)
    except Exception as exc:  # a broken run is a failed row, not a broken study
        reason = f"after the simulation: {_reason(exc)}" if simulated else _reason(exc)
        return Outcome(_failed_row(spec, reason), record, trace)


def store(spec: RunSpec, done: Outcome, runs_dir: Path) -> dict[str, object]:
    """Write a run's time series ``runs_dir/<run_id>.parquet`` (if it has one) and then its
    row ``.json`` (its 'done' mark), with their digests; return the row (failed if the time
    series could not be written)."""
    row, record = done.row, done.record
    if done.trace is not None:
        try:
            record = record | {TRACE_DIGEST: write_time_series(runs_dir, spec.run_id, done.trace)}
        except Exception as exc:  # a full disk fails this run, not the study
            row = _failed_row(spec, f"after the simulation: its time series: {_reason(exc)}")
    write_row(runs_dir, spec.run_id, row, record)
    return row


def execute(spec: RunSpec, runs_dir: Path) -> dict[str, object]:
    """Run one spec and write its results into ``runs_dir``; return its row."""
    return store(spec, outcome(spec), runs_dir)


def _time_series(spec: RunSpec, result) -> pd.DataFrame:
    """The run's time series: the simulator's trace with the path deviation and the
    controller's status per sample."""
    scenario = spec.scenario
    path = scenario.driver.path if scenario.driver is not None else None
    trace = with_deviation(result.trace, spec.simulation.sample_time, scenario.deviation_from, path)
    trace["controller_status"] = [
        *result.controller_status,
        *[""] * (len(trace) - len(result.controller_status)),
    ]
    return trace


def _evaluated(
    spec: RunSpec, car: CarModel, driver, result, trace: pd.DataFrame
) -> dict[str, object]:
    """The simulated run's summary row."""
    metrics = run_metrics(trace, driver.braking_start, spec.simulation.sample_time)
    metrics |= braking_split_metrics(trace, metrics["braking_energy_J"], car.params)
    metrics |= wheel_metrics(trace, spec.simulation.sample_time)
    stopped = result.reason.startswith("stopped")
    metrics |= stopping_metrics(trace, driver.braking_start, stopped, car.params.vehicle.g)
    row = _row(spec, result.status, result.reason) | metrics
    row |= _standard_columns(spec, car, trace, result.status)
    if spec.bound and result.status == "ok":
        row |= _bound_columns(car, trace, driver.braking_start, spec, metrics)
    return row | {"wall_time_s": result.wall_time_s}


Executor = Literal["local", "dask"]  # a process pool on this machine, or a Dask cluster


class SchedulerError(RuntimeError):
    """The Dask scheduler a study was sent to cannot be reached."""


def _dask_results(
    specs: list[RunSpec], runs_dir: Path, jobs: int, scheduler: str | None
) -> Iterator[tuple[int, dict]]:
    """(index, row) from a Dask cluster: the one at ``scheduler``, else a LocalCluster of
    ``jobs`` single-threaded worker processes. A worker gets the RunSpec alone (the car as
    content: no file path, no output folder) and hands back the run's :class:`Outcome`; this
    process writes it into ``runs_dir``, so the workers need no file system of ours."""
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=jobs,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            local_directory=tempfile.gettempdir(),  # not dask-scratch-space in the cwd
        )
    try:
        client = Client(cluster if cluster is not None else scheduler, timeout="10s")
    except OSError as exc:  # distributed's way of saying nobody answered at that address
        if cluster is not None:
            cluster.close()
        raise SchedulerError(f"no Dask scheduler answered at {scheduler}: {exc}") from None
    try:
        futures = {
            client.submit(outcome, spec, key=f"run-{spec.run_id}", pure=False): i
            for i, spec in enumerate(specs)
        }
        for future in as_completed(futures):
            i = futures[future]
            try:
                done = future.result()
            except Exception as exc:  # the worker itself died
                yield i, _failed_row(specs[i], f"worker failed: {type(exc).__name__}: {exc}")
                continue
            yield i, store(specs[i], done, runs_dir)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _results(
    specs: list[RunSpec],
    runs_dir: Path,
    jobs: int,
    executor: Executor = "local",
    scheduler: str | None = None,
) -> Iterator[tuple[int, dict]]:
    """(index, summary row) for every spec, in completion order."""
    if executor == "dask":
        yield from _dask_results(specs, runs_dir, jobs, scheduler)
        return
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


# µs of the closed loop's own cost per 10 ms sample, of sensors + the VSE from Python, measured
# by `workbench bench` (issue 7's note), a worker's start (spawn, imports: 2.0 s measured) and
# its build of a car and closed loop from the compile cache (0.14 s measured; a car the cache
# has not got compiles in ~2.5 s): the estimate's model where this machine has measured none
SAMPLE_US = 130.0
VSE_STEP_US = 350.0
WORKER_START_S = 2.0
CAR_SETUP_S = 0.3
# the client's own start (imports, the study's load) and one report figure's rendering (measured:
# 60 figures of the standard study in 26 s, the other core busy)
CLIENT_START_S = 2.0
FIGURE_S = 0.4
MEASURED_FILES = 4000  # the most recent stored runs the calibration reads
BUILT_S = 0.05  # a controller "built" faster than this was the worker's already


def config_key(controller: str, tuning: dict) -> str:
    """A controller configuration's key: its family and tuning."""
    return controller + json.dumps(tuning, sort_keys=True, default=str)


@dataclass(frozen=True)
class Measured:
    """What runs have cost on this machine (:func:`measured_costs`): per controller family,
    whether a state estimator ran and how the run was driven (:func:`run_kind`), the median
    cost per sample [µs] of a whole run in its worker (the driver's steady solves, the
    simulation, the metrics and the bound; the simulation alone for runs stored before the
    whole run was timed); per configuration
    (family and tuning), its latest build in a worker that did not have it [s] (a compile, or
    a load from the compile cache); the median build of a car and its closed loop that a
    worker did not have [s] (None: none measured); and the builds of cars and controllers
    per stored run [s] (a search whose every candidate is a new car pays them run by run)."""

    sample_us: dict[tuple[str, bool, str], float]
    build_s: dict[str, float]
    setup_s: float | None = None
    build_per_run_s: float | None = None  # the car's and controller's builds, a run's share


def _per_sample_s(row: dict, record: dict) -> float:
    """A stored run's cost without its builds [s]: the whole run where it was timed, else
    its simulation."""
    whole = record.get("run_s")
    if isinstance(whole, float):
        return (
            whole - float(record.get("setup_s", 0.0)) - float(record.get("controller_build_s", 0.0))
        )
    return float(row["wall_time_s"])


def measured_costs(folders: Iterable[Path]) -> Measured:
    """:class:`Measured` from the stored runs (``<folder>/runs/*.json``, the most recent
    :data:`MEASURED_FILES`; samples of runs that ended ``ok``)."""
    files = [f for folder in folders for f in (folder / "runs").glob("*.json")]
    files = sorted(files, key=lambda f: f.stat().st_mtime)[-MEASURED_FILES:]
    costs: dict[tuple[str, bool, str], list[float]] = {}
    whole: dict[tuple[str, bool, str], list[float]] = {}  # runs timed whole
    builds: dict[str, float] = {}
    setups: list[float] = []
    shares: list[float] = []
    for path in files:
        try:
            row = json.loads(path.read_text())
            record = row.get("record") or {}
            samples = record["scenario"]["duration"] * record["simulation"]["controller_rate_hz"]
            wall = _per_sample_s(row, record)
        except (OSError, ValueError, KeyError, TypeError):  # not a run row of this version
            continue
        build = record.get("controller_build_s")
        if isinstance(build, float) and build > BUILT_S and "tuning" in record:
            builds[config_key(str(row["controller"]), record["tuning"])] = build
        setup = record.get("setup_s")
        if isinstance(setup, float):
            shares.append(setup + float(record.get("controller_build_s", 0.0)))
            if setup > BUILT_S:
                setups.append(setup)
        if row.get("status") != "ok" or not samples or not math.isfinite(wall):
            continue
        estimator = "estimated" in (row.get("info_state"), row.get("info_mu"))
        kind = (str(row["controller"]), estimator, _driving(record["scenario"]))
        timed = whole if isinstance(record.get("run_s"), float) else costs
        timed.setdefault(kind, []).append(1e6 * wall / samples)
    # a kind's runs timed whole where it has any: the older ones timed the simulation alone
    sample_us = {kind: float(np.median(v)) for kind, v in (costs | whole).items()}
    return Measured(sample_us, builds, float(np.median(setups)) if setups else None,
                    float(np.mean(shares)) if shares else None)  # fmt: skip


def _driving(scenario: dict) -> str:
    """A scenario's (as dumped) manoeuvre kind, else "driver" where a driver steers, else
    "open loop"."""
    manoeuvre = scenario.get("manoeuvre")
    if isinstance(manoeuvre, dict) and "kind" in manoeuvre:
        return str(manoeuvre["kind"])
    return "driver" if scenario.get("driver") is not None else "open loop"


def run_kind(spec: RunSpec) -> tuple[str, bool, str]:
    """What a run's cost per sample depends on: its family, whether the state estimator runs
    (its Python step is ~0.35 ms a sample) and how it is driven (:func:`_driving`: a
    manoeuvre's demands move an NMPC's cost per sample by 10x, measured in the standard
    study; a preview driver adds its Python step and its path's steady solves)."""
    driving = _driving(spec.scenario.model_dump(mode="json", include={"manoeuvre", "driver"}))
    return spec.controller, spec.information.uses_estimator, driving


def run_s(spec: RunSpec, measured: Measured | None = None) -> float:
    """One run in its worker, without its builds [s]: its samples at the measured cost of
    its kind (:func:`run_kind`, :func:`measured_costs`), else at the largest of its family's
    measured otherwise driven, else at the model's (the loop, the family's step, the VSE)."""
    steps = spec.scenario.duration * spec.simulation.controller_rate_hz
    kind = run_kind(spec)
    if measured and kind in measured.sample_us:
        return steps * measured.sample_us[kind] * 1e-6
    # driven otherwise: the family's runs driven in any way measured, the largest
    alike = [us for k, us in (measured.sample_us.items() if measured else []) if k[:2] == kind[:2]]
    if alike:
        return steps * max(alike) * 1e-6
    plant = SAMPLE_US * spec.simulation.sample_time / 0.01
    family = CONTROLLERS[spec.controller]
    step = family.step_us(family.tuning.model_validate(spec.tuning))
    step += VSE_STEP_US if spec.information.uses_estimator else 0.0
    return steps * (plant + step) * 1e-6


def machine_folders(out_dir: Path) -> list[Path]:
    """The folders whose stored results calibrate the estimates: ``out_dir`` (and its
    search's ``evaluations``) and every folder of ``results/`` that holds runs."""
    stored = {path.parent for path in Path("results").glob("**/runs")}
    return [out_dir, out_dir / "evaluations", *sorted(stored)]


def machine_costs(out_dir: Path) -> Measured:
    """:func:`measured_costs` of the runs this machine has stored (:func:`machine_folders`)."""
    return measured_costs(machine_folders(out_dir))


def build_s(spec: RunSpec, measured: Measured | None) -> float:
    """The configuration's latest measured build, else its family's cold compile
    (:attr:`controllers.registry.ControllerSpec.build_s`)."""
    known = measured.build_s.get(config_key(spec.controller, spec.tuning)) if measured else None
    if known is not None:
        return known
    family = CONTROLLERS[spec.controller]
    return family.build_s(family.tuning.model_validate(spec.tuning))


def estimated_wall_s(specs: list[RunSpec], jobs: int, measured: Measured | None = None) -> float:
    """The wall time of running ``specs`` on ``jobs`` workers and writing the report [s]: the
    runs (:func:`run_s`) and every worker's builds of the cars and configurations it meets
    (:func:`build_s`) shared out over the workers, the workers' and the client's start, and
    the report's figures."""
    if not specs:
        return 0.0
    workers = max(1, min(jobs, len(specs)))
    return (batch_s(specs, workers, measured) + CLIENT_START_S
            + FIGURE_S * planned_figures(specs))  # fmt: skip


def batch_s(specs: list[RunSpec], workers: int, measured: Measured | None = None) -> float:
    """One :func:`run_all` of ``specs`` on ``workers`` fresh workers [s]: the runs and every
    worker's builds of the cars and configurations it meets, shared out, and the workers'
    start. A worker builds each car and configuration it runs once: min(workers, its runs)
    builds of each."""
    runs = sum(run_s(spec, measured) for spec in specs)
    configs = Counter(config_key(spec.controller, spec.tuning) for spec in specs)
    one = {config_key(spec.controller, spec.tuning): spec for spec in specs}  # one tuning each
    builds = sum(build_s(one[key], measured) * min(workers, n) for key, n in configs.items())
    setup = measured.setup_s if measured and measured.setup_s is not None else CAR_SETUP_S
    builds += sum(setup * min(workers, n) for n in Counter(map(car_key, specs)).values())
    return (runs + builds) / workers + WORKER_START_S * (workers > 1)


def planned_figures(specs: list[RunSpec]) -> int:
    """The figures the report of ``specs`` draws: six per scenario, and an estimation figure
    per scenario and estimating condition."""
    conditions = {(spec.scenario.name, spec.information_name): spec for spec in specs}
    figures = 6 * len({name for name, _ in conditions})
    return figures + sum(spec.information.uses_estimator for spec in conditions.values())


def pending(specs: list[RunSpec], runs_dir: Path) -> list[int]:
    """Indices of the specs without a stored result (a broken one counts as none)."""

    def stored(spec: RunSpec) -> bool:
        try:
            return finished_row(spec, runs_dir) is not None
        except BrokenRunError:
            return False

    return [i for i, spec in enumerate(specs) if not stored(spec)]


def run_all(
    specs: list[RunSpec],
    out_dir: Path,
    jobs: int,
    on_done: Callable[[dict], None] | None = None,
    executor: Executor = "local",
    scheduler: str | None = None,
) -> pd.DataFrame:
    """Run every spec without a stored result (``executor`` local: ``jobs`` processes, 1 runs
    in this process; dask: a LocalCluster of ``jobs`` workers or the cluster at
    ``scheduler``); write ``summary.csv`` and ``summary.parquet`` from all the specs' rows, in
    spec order."""
    runs_dir = out_dir / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    for line in set_aside_broken(specs, runs_dir):
        logging.getLogger(__name__).warning(line)
    rows: list[dict[str, object] | None] = [finished_row(spec, runs_dir) for spec in specs]
    first: dict[str, int] = {}
    for i, spec in enumerate(specs):
        first.setdefault(spec.run_id, i)
    # one execution per content address: two tunings that resolve alike share a run
    todo = [i for i, row in enumerate(rows) if row is None and first[specs[i].run_id] == i]
    for row in rows:
        if row is not None and on_done:
            on_done(row)
    for k, row in _results([specs[i] for i in todo], runs_dir, jobs, executor, scheduler):
        rows[todo[k]] = row
        if on_done:
            on_done(row)
    for i, spec in enumerate(specs):
        if rows[i] is None:  # a duplicate of a run above: its row, under this spec's labels
            source = rows[first[spec.run_id]]
            assert source is not None  # the first spec of each content address has its row
            duplicate = source | _row(spec, str(source["status"]), str(source["reason"]))
            rows[i] = duplicate
            if on_done:
                on_done(duplicate)
    columns = SUMMARY_COLUMNS + (BOUND_COLUMNS if any(s.bound for s in specs) else [])
    columns += STANDARD_COLUMNS if any(s.scenario.manoeuvre for s in specs) else []
    summary = pd.DataFrame(rows, columns=columns)
    write_summary(summary, out_dir)
    return summary


def write_summary(summary: pd.DataFrame, out_dir: Path) -> None:
    """Write ``summary.csv`` and ``summary.parquet`` into ``out_dir`` (atomically)."""
    with atomic_path(out_dir / "summary.csv") as tmp:
        summary.to_csv(tmp, index=False)
    with atomic_path(out_dir / "summary.parquet") as tmp:
        summary.to_parquet(tmp, index=False)
