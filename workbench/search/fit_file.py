"""Fit files: which of a study's unknowns to identify, against which targets, with what budget.

A fit YAML holds ``name``, optional ``description`` and ``output`` (default
``results/fits/<name>``), ``study`` (a study file, relative to the fit file), ``parameters``
(name -> :class:`FreeParameter`: a ``scenario.``, ``tuning.``, ``simulation.`` or ``params.``
path, the bounds, the scale and why that range is plausible), ``targets``
(:class:`Targets`: the study's ``paper_values`` or a CSV of measured metrics, the metrics with a
weight and a normalisation, the rows held out of the fit), ``optimiser`` (:class:`Optimiser`)
and optionally ``extends`` (another fit file whose keys this one overrides, mapping by mapping).

A scenario path sets the field in every scenario of the study, a tuning path in every tuning
that has the field (as a study's sweep axes do), a simulation path the simulation settings, a
params path one key of the parameter files (``params.motor.gear_ratio``) on top of the study's
own car. A bad file raises :class:`FitError`: one paragraph naming the file, the key, the value
and what is allowed; nothing is written.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from controllers.base import unit_of, value_at
from models.config_file import (
    ConfigError,
    get_path,
    set_path,
)
from models.parameters import (
    load_params,
    params_data,
)
from workbench.config import Strict
from workbench.files import digest
from workbench.sim.scenarios import Scenario
from workbench.sim.simulator import SimulationSettings
from workbench.studies.load import (
    LoadedStudy,
    RunSpec,
)

ROW_KEYS = ("scenario", "controller", "tuning")
FITTED_LABEL = "fitted"  # the params label of a candidate's car


class FitError(ConfigError):
    """A fit file cannot be read or does not describe a valid fit."""


def _checked_path(path: str) -> str:
    """``path`` if it names a field of a scenario, tuning, the simulation or the car."""
    if path.split(".", 1)[0] not in ("scenario", "tuning", "simulation", "params") or (
        "." not in path
    ):
        raise ValueError(
            f"path {path!r} must start with 'scenario.', 'tuning.', 'simulation.' or "
            "'params.' and name a field"
        )
    return path


class FreeParameter(Strict):
    """One unknown: where it lives, its plausible range and how the optimiser sees it."""

    path: str = Field(
        description="scenario.<field>, tuning.<field>, simulation.<field> or "
        "params.<section>.<key> (a vector element: tuning.Q.2)"
    )
    bounds: tuple[float, float]
    scale: Literal["linear", "log"] = Field(
        default="linear", description="the optimiser searches the value (linear) or its log"
    )
    start: float | None = Field(
        default=None, description="the first guess (default: the study's own value)"
    )
    why: str = Field(default="", description="where the range comes from (printed in the report)")

    @field_validator("path")
    @classmethod
    def _head(cls, path: str) -> str:
        return _checked_path(path)

    @model_validator(mode="after")
    def _ordered(self) -> FreeParameter:
        lo, hi = self.bounds
        if not lo < hi:
            raise ValueError(f"bounds [{lo}, {hi}]: the lower bound must be below the upper")
        if self.scale == "log" and lo <= 0.0:
            raise ValueError(f"bounds [{lo}, {hi}]: a log scale needs a lower bound > 0")
        if self.start is not None and not lo <= self.start <= hi:
            raise ValueError(f"start {self.start} is outside the bounds [{lo}, {hi}]")
        return self

    def to_unit(self, value: float) -> float:
        """``value`` as the optimiser sees it: 0 at the lower bound, 1 at the upper."""
        return unit_of(value, self.bounds, self.scale)

    def from_unit(self, unit: float) -> float:
        """The value at ``unit`` (clipped into the bounds)."""
        return value_at(unit, self.bounds, self.scale)


class Metric(Strict):
    """A target metric's weight and normalisation: residual = sqrt(weight) (ours - target) / n
    with n = |target| (``relative``) or the number given (in the metric's unit)."""

    weight: float = Field(default=1.0, gt=0.0)
    normalise: Literal["relative"] | float = "relative"

    @field_validator("normalise")
    @classmethod
    def _positive(cls, value: Literal["relative"] | float) -> Literal["relative"] | float:
        if not isinstance(value, str) and value <= 0.0:
            raise ValueError("a normalising scale must be > 0 (or 'relative')")
        return value


class Targets(Strict):
    """What to match: the study's ``paper_values`` or a CSV (columns scenario, controller,
    tuning and the metrics), the metrics, the rows left out of the fit (``holdout``: a row is
    held out when it matches every key given) and, per target tuning, the study's tuning that
    plays it (``tuning_for``, e.g. the paper's Q2 played by the study's Q2_SI)."""

    source: str = Field(
        default="paper_values",
        description="'paper_values' or a CSV file (relative to the fit file)",
    )
    metrics: dict[str, Metric] = Field(min_length=1)
    holdout: dict[Literal["scenario", "controller", "tuning"], list[str]] = Field(
        default_factory=dict
    )
    tuning_for: dict[str, str] = Field(default_factory=dict)


class Optimiser(Strict):
    """CMA-ES (the ``cma`` package): derivative free, it ranks candidates rather than using
    their values' differences (robust to a simulation's non-smooth metrics), and each
    generation is a batch of independent runs for the study executor."""

    evaluations: int = Field(default=60, ge=2, le=100000)
    population: int | None = Field(default=None, ge=2, le=1000)
    sigma0: float = Field(
        default=0.25,
        gt=0.0,
        le=1.0,
        description="initial step, as a fraction of each parameter's range",
    )
    seed: int = Field(default=1, ge=1)


class Fit(Strict):
    """A fit file, validated."""

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")
    description: str = ""
    output: str | None = None
    study: str
    parameters: dict[str, FreeParameter] = Field(min_length=1)
    # a reading held for the whole fit: path -> value, set like a free parameter's path
    fixed: dict[str, float | str | bool] = Field(default_factory=dict)
    targets: Targets
    optimiser: Optimiser = Field(default_factory=Optimiser)

    @field_validator("fixed")
    @classmethod
    def _fixed_paths(cls, fixed: dict[str, Any]) -> dict[str, Any]:
        for path in fixed:
            _checked_path(path)
        return fixed

    @model_validator(mode="after")
    def _fixed_or_free(self) -> Fit:
        both = sorted(set(self.fixed) & {p.path for p in self.parameters.values()})
        if both:
            raise ValueError(f"{both} are both fixed and free: give each path once")
        return self


@dataclass(frozen=True)
class TargetRow:
    """One row to match: its key, the study's tuning that plays it, the target metrics and
    whether it is held out of the fit."""

    scenario: str
    controller: str
    tuning: str
    played_by: str
    values: dict[str, float]
    held_out: bool

    @property
    def key(self) -> str:
        """scenario / controller / tuning."""
        return f"{self.scenario} / {self.controller} / {self.tuning}"


@dataclass(frozen=True)
class LoadedFit:
    """A validated fit: its file, the study, the target rows and each row's base run."""

    fit: Fit
    path: Path
    study: LoadedStudy
    rows: list[TargetRow]
    base_runs: list[RunSpec]  # one per row, the study's run at its own values
    params_override: dict[str, Any]  # the study's own parameter file's content ({} if none)

    @property
    def output(self) -> Path:
        """The fit's folder: its ``output`` or ``results/fits/<name>``."""
        return Path(self.fit.output) if self.fit.output else Path("results/fits") / self.fit.name

    @property
    def names(self) -> list[str]:
        """The free parameters' names, in the file's order."""
        return list(self.fit.parameters)

    def default_values(self) -> dict[str, float]:
        """Each free parameter's value in the study as written."""
        return {name: float(self.current(name)[1]) for name in self.fit.parameters}

    def current(self, name: str) -> tuple[bool, Any]:
        """(found, value) of a free parameter in the first target row's run that has it."""
        return self.at(self.fit.parameters[name].path)

    def at(self, path: str) -> tuple[bool, Any]:
        """(found, value) of ``path`` in the first target row's run that has it."""
        for run in self.base_runs:
            found, value = _current(run, self.params_override, path)
            if found:
                return found, value
        return False, None

    def start(self) -> dict[str, float]:
        """The first guess: each parameter's ``start`` or, without one, the study's value
        (clipped into the bounds)."""
        defaults = self.default_values()
        out = {}
        for name, p in self.fit.parameters.items():
            lo, hi = p.bounds
            out[name] = p.start if p.start is not None else min(max(defaults[name], lo), hi)
        return out

    def specs(self, values: Mapping[str, float], rows: list[int] | None = None) -> list[RunSpec]:
        """The target rows' runs (those at the indices ``rows``, default all) with the free
        parameters at ``values`` (name -> value)."""
        chosen = range(len(self.rows)) if rows is None else rows
        car = self._car(values)
        return [self._applied(self.base_runs[i], values, car) for i in chosen]

    def study_specs(self, values: Mapping[str, float]) -> list[RunSpec]:
        """Every run of the study with the free parameters at ``values``."""
        car = self._car(values)
        return [self._applied(run, values, car) for run in self.study.runs]

    def _settings(self, values: Mapping[str, float]) -> list[tuple[str, Any]]:
        """(path, value) of the fixed readings, then of the free parameters at ``values``."""
        free = [(self.fit.parameters[name].path, value) for name, value in values.items()]
        return [*self.fit.fixed.items(), *free]

    def _car(self, values: Mapping[str, float]) -> dict[str, Any]:
        """The run fields of the candidate's car: {} where no ``params.`` value changes the
        study's own car."""
        params = dict(self.params_override)
        for path, value in self._settings(values):
            head, *rest = path.split(".")
            if head == "params":
                params = set_path(params, rest, value)
        if params == self.params_override:
            return {}
        car = load_params(params)
        return {"params": car, "params_sha256": digest(car.model_dump()),
                "params_label": FITTED_LABEL}  # fmt: skip

    def _applied(self, run: RunSpec, values: Mapping[str, float], car: dict[str, Any]
                 ) -> RunSpec:  # fmt: skip
        scenario = run.scenario.source()
        tuning = dict(run.tuning)
        simulation = run.simulation.model_dump(mode="json")
        for path, value in self._settings(values):
            head, *rest = path.split(".")
            if head == "scenario":
                scenario = set_path(scenario, rest, value)
            elif head == "tuning" and rest[0] in tuning:
                tuning = set_path(tuning, rest, value)
            elif head == "simulation":
                simulation = set_path(simulation, rest, value)
        return dataclasses.replace(
            run,
            scenario=Scenario.model_validate(scenario),
            tuning=tuning,
            simulation=SimulationSettings.model_validate(simulation),
            **car,
        )


def _current(run: RunSpec, params: dict[str, Any], path: str) -> tuple[bool, Any]:
    """(found, value) of a free parameter's path in the run (params: in the parameter data)."""
    head, *rest = path.split(".")
    source: Any = {
        "scenario": run.scenario.source(),
        "tuning": run.tuning,
        "simulation": run.simulation.model_dump(mode="json"),
        "params": params_data(params),
    }[head]
    return get_path(source, rest)
