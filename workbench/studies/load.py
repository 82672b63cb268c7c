"""Study files: scenarios x controllers x tunings (x sweep axes), parsed once into typed objects.

A study YAML holds ``name``, optional ``description``, ``output`` (default
``results/<name>``), ``params`` (a parameter override file, relative to the study file),
``simulation`` (:class:`~workbench.sim.simulator.SimulationSettings`), ``scenarios``
(:class:`~workbench.sim.scenarios.Scenario`), ``controllers`` (a name from the registry and named
tunings) and an optional ``sweep``: ``axes`` mapping a field path (``scenario.mu``,
``scenario.braking.decel``, ``tuning.<field>``, ``tuning.Q.2`` for one element of a vector
field) to a list of values or a
``{linspace: [start, stop, n]}`` / ``{logspace: [start_exp, stop_exp, n]}`` spec (the axis
``seed`` sweeps the sensor-noise seed); the runs are the cartesian product (``mode: product``)
or the element-wise zip (``mode: zip``) of the axes.

What the controllers know (:mod:`workbench.sim.information`): ``information`` maps a condition name
to :class:`~workbench.sim.information.Information` (default ``{truth: {}}``), every condition runs
every scenario x controller x tuning; ``seed`` (default 0) seeds the sensor noise, ``sensors`` is
an override file for ``models/params/sensors.yaml`` and ``estimator`` the VSE's tuning
(:class:`~controllers.vse.VSETuning`).

A bad file raises :class:`StudyError`: one paragraph naming the file, the key path, the value
and what is allowed.
"""

from __future__ import annotations

import importlib.metadata
import itertools
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from controllers.registry import CONTROLLERS
from controllers.vse import VSETuning
from models.config_file import read_mapping, set_path, validation_detail
from models.parameters import (
    ModelParams,
    ParameterError,
    SensorSet,
    load_params,
    load_sensors,
)
from workbench.files import digest
from workbench.sim.fmu_plant import PlantFmu, PlantFmuError, check_plant_fmu
from workbench.sim.information import Information
from workbench.sim.scenarios import Scenario
from workbench.sim.simulator import SimulationSettings
from workbench.studies.identity import simulation_identity, tuning_identity
from workbench.studies.schema import Study, StudyError

PACKAGE_VERSION = importlib.metadata.version("regen-workbench")
DEFAULT_PARAMS_LABEL = "models/params (default)"  # the car of a study that names no params


@dataclass(frozen=True)
class RunSpec:
    """One fully resolved run: everything a worker needs to rebuild and run it."""

    study: str
    scenario: Scenario
    controller: str
    tuning_name: str
    tuning: dict[str, Any]
    simulation: SimulationSettings
    # the car as content, not a file: a worker needs no file system of the client's
    params: ModelParams
    params_sha256: str  # of the resolved model parameters, whatever file they came from
    package_version: str
    params_label: str = DEFAULT_PARAMS_LABEL  # the file's name, or the default set's label
    bound: bool = False  # also compute the clairvoyant energy bound of this run
    information_name: str = "truth"
    # controller_params holds the ECU model's file name (a label); its content is below
    information: Information = field(default_factory=Information)
    controller_params: ModelParams | None = None  # the ECU model's resolved parameters
    controller_params_sha256: str | None = None  # of the ECU model's resolved parameters
    seed: int = 0
    sensors: SensorSet | None = None  # None: models/params/sensors.yaml
    estimator: VSETuning = field(default_factory=VSETuning)
    plant: PlantFmu | None = None  # None: the built-in plant

    @cached_property
    def run_id(self) -> str:
        """Content address: a hash of the run's fully resolved configuration, the model
        parameters and the package version (the study's name and labels are not in it); of the
        information condition only what differs from the truth (so truth runs keep their ids),
        and the seed, sensors and estimator only where a VSE runs (elsewhere they change
        nothing, and runs that differ only by them execute once); the tuning and the
        simulation settings as :mod:`workbench.studies.identity`'s policy takes them. Computed
        once per spec."""
        config: dict[str, object] = {
            "scenario": self.scenario.model_dump(mode="json"),
            "controller": self.controller,
            "tuning": tuning_identity(self.controller, self.tuning),
            "simulation": simulation_identity(self.simulation),
            "params": self.params_sha256,
            "package": self.package_version,
            "bound": self.bound,
        }
        info = self.information.model_dump(mode="json", exclude_defaults=True)
        if self.controller_params_sha256 is not None:
            info["controller_params"] = self.controller_params_sha256
        if info:
            config["information"] = info
        if self.plant is not None:  # the FMU by its content, with its map
            config["plant"] = {"fmu": self.plant.sha256, "map": self.plant.map.model_dump()}
        if self.information.uses_estimator:
            config["seed"] = self.seed
            config["sensors"] = (self.sensors or load_sensors()).model_dump(mode="json")
            config["estimator"] = self.estimator.model_dump(mode="json")
        return digest(config)[:16]


@dataclass(frozen=True)
class LoadedStudy:
    """A validated study with its runs expanded."""

    study: Study
    path: Path
    runs: list[RunSpec]

    @property
    def output(self) -> Path:
        """The output folder: the study's ``output`` or ``results/<name>``."""
        return Path(self.study.output) if self.study.output else Path("results") / self.study.name


def _describe_error(label: str, exc: ValidationError, data: Any, prefix: str = "") -> str:
    """One paragraph: file, key path (after ``prefix``), value, and what is allowed."""
    return f"{label}: {validation_detail(exc, data, prefix)}"


def _apply(
    point: dict[str, Any], scenario: dict[str, Any], tuning: dict[str, Any], defaults: dict
) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """Scenario and tuning with one sweep point's values set; the tuning values that applied."""
    applied: dict[str, Any] = {}
    fields = set(defaults)
    for path, value in point.items():
        head, *rest = path.split(".")
        if head == "seed":
            continue
        if head == "scenario":
            scenario = set_path(scenario, rest, value)
        elif rest[0] in fields:  # a tuning axis applies only where the field exists
            if rest[0] not in tuning and len(rest) > 1:  # indexing a default: start from it
                tuning = dict(tuning, **{rest[0]: defaults[rest[0]]})
            tuning = set_path(tuning, rest, value)
            applied[".".join(rest)] = value
    return scenario, tuning, applied


def _check_axes(study: Study, label: str) -> None:
    """Every ``tuning.`` axis names a field some controller of the study has, and a vector
    index within that field's length (scenario axes are checked when the scenario is built)."""
    if study.sweep is None:
        return
    schemas = {entry.name: CONTROLLERS[entry.name].tuning for entry in study.controllers}
    for path in study.sweep.axes:
        head, *rest = path.split(".")
        if head != "tuning":
            continue
        field_name, *index = rest
        owners = {name: schema for name, schema in schemas.items()
                  if field_name in schema.model_fields}  # fmt: skip
        where = f"{label}: sweep axis '{path}'"
        if not owners:
            fields = sorted({f for schema in schemas.values() for f in schema.model_fields})
            raise StudyError(
                f"{where}: no controller of this study ({', '.join(schemas)}) has a tuning field "
                f"'{field_name}'; their fields are {fields}."
            )
        if not index:
            continue
        for name, schema in owners.items():
            default = schema().model_dump(mode="json")[field_name]
            if not isinstance(default, list) or len(index) > 1:
                raise StudyError(
                    f"{where}: '{field_name}' of {name} is not a vector; give the axis as "
                    f"'tuning.{field_name}'."
                )
            if not index[0].isdigit() or int(index[0]) >= len(default):
                raise StudyError(
                    f"{where}: index {index[0]!r} of '{field_name}' ({name}: {len(default)} "
                    f"values) must be a whole number from 0 to {len(default) - 1}."
                )


def _with_preset(label: str, family: str, name: str, values: dict[str, Any]) -> dict[str, Any]:
    """A tuning's fields: ``{preset: NAME, ...}`` is the family's named tuning with the other
    fields given set on top of it."""
    if "preset" not in values:
        return dict(values)
    rest = {k: v for k, v in values.items() if k != "preset"}
    presets = CONTROLLERS[family].presets
    if values["preset"] not in presets:
        known = ", ".join(presets) or "none"
        raise StudyError(
            f"{label}: 'controllers[{family}].tunings.{name}.preset' = {values['preset']!r}: "
            f"{family} has no such named tuning; known: {known}."
        )
    return dict(presets[values["preset"]]) | rest


def _tuning_label(name: str, applied: dict[str, Any]) -> str:
    if not applied:
        return name
    values = ",".join(
        f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in applied.items()
    )
    return f"{name}[{values}]"


@dataclass(frozen=True)
class Car:
    """A car a study names: its resolved parameters, their digest and its label."""

    params: ModelParams
    sha256: str
    label: str


def _car(label: str, key: str, path: str | None) -> Car:
    """The parameters of the file a study names (None: the default set). StudyError names
    the key and what is wrong."""
    try:
        params = load_params(path)
    except ParameterError as exc:
        raise StudyError(f"{label}: '{key}': {exc}") from None
    name = Path(path).name if path else DEFAULT_PARAMS_LABEL
    return Car(params, digest(params.model_dump()), name)


def _resolved(
    study: Study,
    label: str,
    scenario: Scenario,
    family: str,
    tuning_name: str,
    values: dict[str, Any],
    point: dict[str, Any],
) -> tuple[Scenario, Any, dict[str, Any]]:
    """One run's scenario and tuning at a sweep ``point`` (validated), and the tuning's values
    the point set; StudyError naming the scenario, the tuning and the point otherwise."""
    spec = CONTROLLERS[family]
    values = _with_preset(label, family, tuning_name, values)
    try:
        scen, tun, applied = _apply(
            point, scenario.source(), values, spec.tuning().model_dump(mode="json")
        )
    except ValueError as exc:  # an index into a list of the scenario or the tuning
        raise StudyError(
            f"{label}: sweep point {point} on scenarios[{scenario.name}] / "
            f"controllers[{family}].tunings.{tuning_name}: {exc}."
        ) from None
    try:
        scenario_run = Scenario.model_validate(scen)
    except ValidationError as exc:
        where = f"scenarios[{scenario.name}] (sweep point {point})"
        raise StudyError(_describe_error(label, exc, scen, where)) from None
    if study.bound and scenario_run.road is not None:
        raise StudyError(
            f"{label}: 'bound' = true, but scenario {scenario.name!r} has a road of "
            "patches: the clairvoyant bound takes one friction for the four wheels; "
            "set bound: false or remove 'road'."
        )
    try:
        tuning = spec.tuning.model_validate(tun)
    except ValidationError as exc:
        where = f"controllers[{family}].tunings.{tuning_name}"
        raise StudyError(_describe_error(label, exc, tun, where)) from None
    return scenario_run, tuning, applied


def _expand(
    study: Study,
    label: str,
    car: Car,
    conditions: dict[str, tuple[Information, Car | None]],
    sensors: SensorSet | None,
    plant: PlantFmu | None,
) -> list[RunSpec]:
    """Every run: scenarios x controllers x tunings x conditions x sweep points, duplicates
    dropped. ``conditions``: name -> (condition, the ECU's own car where it names one)."""
    points = study.sweep.points() if study.sweep else [{}]
    runs: list[RunSpec] = []
    seen: set[tuple[str, str]] = set()
    combos = itertools.product(study.scenarios, study.controllers, conditions.items())
    for scenario, entry, (info_name, (info, ecu)) in combos:
        for (tuning_name, values), point in itertools.product(entry.tunings.items(), points):
            scenario_run, tuning, applied = _resolved(study, label, scenario, entry.name,
                                                      tuning_name, values, point)  # fmt: skip
            run = RunSpec(
                study=study.name,
                scenario=scenario_run,
                controller=entry.name,
                tuning_name=_tuning_label(tuning_name, applied),
                tuning=tuning.model_dump(mode="json"),
                simulation=study.simulation,
                params=car.params,
                params_sha256=car.sha256,
                package_version=PACKAGE_VERSION,
                params_label=car.label,
                bound=study.bound,
                information_name=info_name,
                information=info,
                controller_params=ecu.params if ecu else None,
                controller_params_sha256=ecu.sha256 if ecu else None,
                seed=int(point.get("seed", study.seed)),
                sensors=sensors,
                estimator=study.estimator,
                plant=plant,
            )
            if (tuning_name, run.run_id) not in seen:  # an axis that does not apply adds none
                seen.add((tuning_name, run.run_id))
                runs.append(run)
    return runs


def load_study(path: Path | str) -> LoadedStudy:
    """Read, validate and expand a study file. Raises :class:`StudyError`."""
    path = Path(path)
    return study_from_mapping(read_mapping(path, StudyError, "study"), path, str(path))


def study_from_mapping(data: dict[str, Any], path: Path, label: str) -> LoadedStudy:
    """Validate and expand a study given as a mapping; the files it names are relative to
    ``path``'s folder, and errors name ``label``. Raises :class:`StudyError`."""
    try:
        study = Study.model_validate(data)
    except ValidationError as exc:
        raise StudyError(_describe_error(label, exc, data)) from None
    car = _car(label, "params", study_file(path, label, "params", study.params))
    conditions = {}
    for name, info in study.information.items():
        key = f"information.{name}.controller_params"
        ecu_path = study_file(path, label, key, info.controller_params)
        ecu = _car(label, key, ecu_path) if ecu_path is not None else None
        named = info.model_copy(update={"controller_params": ecu.label if ecu else None})
        conditions[name] = (named, ecu)
    sensors = None
    sensors_path = study_file(path, label, "sensors", study.sensors)
    if sensors_path is not None:
        try:
            sensors = load_sensors(sensors_path)
        except ParameterError as exc:
            raise StudyError(f"{label}: 'sensors': {exc}") from None
    _check_axes(study, label)
    plant = None
    if study.plant is not None:
        if study.bound:
            raise StudyError(
                f"{label}: 'bound' = true with a 'plant' FMU: the clairvoyant bound solves the "
                "built-in plant's model, not the FMU's; set bound: false."
            )
        try:
            plant = check_plant_fmu(study.plant, path.parent, study.simulation.sample_time)
        except PlantFmuError as exc:
            raise StudyError(f"{label}: {exc}") from None
    runs = _expand(study, label, car, conditions, sensors, plant)
    return LoadedStudy(study=study, path=path, runs=runs)


def study_file(study_path: Path, label: str, key: str, value: str | None) -> str | None:
    """The absolute path of a file a study names (relative to the study file), or None."""
    if value is None:
        return None
    resolved = (study_path.parent / value).resolve()
    if not resolved.is_file():
        raise StudyError(f"{label}: '{key}' = {value!r}: no such file ({resolved}).")
    return str(resolved)
