"""A study's worker: the models, closed loops, information chains and controllers it builds
once and keeps (keyed by content, never by a file), and one run from its spec alone.

Each worker rebuilds the model, the closed loop and the controller from the run's configuration
(nothing CasADi crosses a process boundary; the car travels as content, never as a file path)
and keeps them for its next runs. :func:`outcome` runs one spec and writes nothing: a local
worker stores it itself, a Dask worker hands it back and the client stores it
(:mod:`workbench.studies.executors`).
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
import traceback
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import pandas as pd

from controllers.base import Controller
from controllers.registry import CONTROLLERS
from models.build import CarModel, build_model
from models.parameters import ModelParams, load_sensors
from workbench.sim.information import InformationChain
from workbench.sim.metrics import with_deviation
from workbench.sim.scenarios import Driver, resolve_driver
from workbench.sim.simulator import RunResult, Simulator
from workbench.studies.load import RunSpec
from workbench.studies.record import run_record
from workbench.studies.rows import evaluated_row, failed_row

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


@dataclass(frozen=True)
class Outcome:
    """What a run produced, nothing written yet: its summary row, its record and its time
    series (None where the simulation did not end). A Dask worker hands it back to the
    client, which writes it (:func:`workbench.studies.executors.store`)."""

    row: dict[str, object]
    record: dict[str, object]
    trace: pd.DataFrame | None = None


def error_reason(exc: Exception) -> str:
    """The error's type, message and where it arose (file and line)."""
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
        row = evaluated_row(spec, car, driver, result, trace)
        record["run_s"] = time.perf_counter() - began
        return Outcome(row, record, trace)
    except Exception as exc:  # a broken run is a failed row, not a broken study
        reason = f"after the simulation: {error_reason(exc)}" if simulated else error_reason(exc)
        return Outcome(failed_row(spec, reason), record, trace)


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
