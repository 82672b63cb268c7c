"""What a study will cost on this machine: the wall-time estimate of ``--dry-run`` and of the
progress line, calibrated on the runs this machine has stored (:func:`measured_costs`), else a
model of the closed loop's cost (the constants below, each measured and said where)."""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controllers.registry import CONTROLLERS
from workbench.studies.load import RunSpec
from workbench.studies.worker import car_key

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
