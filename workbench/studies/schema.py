"""The study file's schema: its top-level keys, controllers with named tunings, sweep axes and
published values (pydantic, unknown keys rejected). Reading a file and expanding it into runs
is :mod:`workbench.studies.load`'s."""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from controllers.registry import CONTROLLERS
from controllers.vse import VSETuning
from models.config_file import ConfigError
from workbench.sim.fmu_plant import PlantFmuConfig
from workbench.sim.information import Information
from workbench.sim.scenarios import Scenario, Strict
from workbench.sim.simulator import SimulationSettings


class StudyError(ConfigError):
    """A study file cannot be read or does not describe a valid study."""


_DEFAULT_TUNINGS: dict[str, dict[str, Any]] = {"default": {}}


class ControllerEntry(Strict):
    """A controller family and its named tunings (each a mapping of tuning fields)."""

    name: str
    tunings: dict[str, dict[str, Any]] = Field(default_factory=lambda: _DEFAULT_TUNINGS.copy())

    @field_validator("name")
    @classmethod
    def _known(cls, name: str) -> str:
        if name not in CONTROLLERS:
            raise ValueError(f"unknown controller; known: {sorted(CONTROLLERS)}")
        return name

    @field_validator("tunings")
    @classmethod
    def _named(cls, tunings: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        if not tunings:
            raise ValueError("give at least one tuning (an empty mapping {} uses the defaults)")
        return tunings


class Space(Strict):
    """A sweep axis as evenly spaced values: ``linspace`` or ``logspace`` (start, stop, count)."""

    linspace: tuple[float, float, int] | None = None
    logspace: tuple[float, float, int] | None = None

    @model_validator(mode="after")
    def _one(self) -> Space:
        if (self.linspace is None) == (self.logspace is None):
            raise ValueError("give exactly one of linspace and logspace")
        (_, _, n) = self.linspace or self.logspace or (0.0, 0.0, 0)
        if n < 1:
            raise ValueError("the number of points must be >= 1")
        return self

    def values(self) -> list[float]:
        """The axis' values."""
        if self.linspace is not None:
            start, stop, n = self.linspace
            return [float(v) for v in np.linspace(start, stop, n)]
        assert self.logspace is not None  # the validator asks for exactly one
        start, stop, n = self.logspace
        return [float(v) for v in np.logspace(start, stop, n)]


class Sweep(Strict):
    """Sweep axes (path: values) combined as a product or zipped."""

    axes: dict[str, list[float | int | str | bool] | Space] = Field(min_length=1)
    mode: Literal["product", "zip"] = "product"

    @field_validator("axes")
    @classmethod
    def _paths(cls, axes: dict[str, Any]) -> dict[str, Any]:
        for path in axes:
            head = path.split(".", 1)[0]
            if path != "seed" and (head not in ("scenario", "tuning") or "." not in path):
                raise ValueError(
                    f"axis '{path}' must be 'seed' or start with 'scenario.' or 'tuning.' and "
                    "name a field"
                )
        seeds = axes.get("seed")
        if seeds is not None:
            bad = (
                [v for v in seeds if type(v) is not int or v < 0]
                if isinstance(seeds, list)
                else [seeds]
            )
            if bad:
                raise ValueError(
                    f"axis 'seed' takes whole numbers >= 0 (the sensor noise's seeds), got {bad}"
                )
        return axes

    def points(self) -> list[dict[str, Any]]:
        """Every combination of axis values, as {path: value}."""
        names = list(self.axes)
        values = [a.values() if isinstance(a, Space) else list(a) for a in self.axes.values()]
        if self.mode == "zip":
            lengths = {len(v) for v in values}
            if len(lengths) != 1:
                raise StudyError(f"sweep mode zip needs axes of equal length, got {lengths}")
            combos: Iterable[tuple[Any, ...]] = zip(*values, strict=True)
        else:
            combos = itertools.product(*values)
        return [dict(zip(names, c, strict=True)) for c in combos]


class PaperValue(Strict):
    """A published result to print beside ours (paper section 4)."""

    scenario: str
    controller: str
    tuning: str
    deviation_20s_m: float
    recuperated_energy_J: float
    regen_efficiency: float = Field(ge=0.0, le=1.0)


class Study(Strict):
    """A study file, validated (docs/studies.md)."""

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")
    description: str = ""
    output: str | None = None
    params: str | None = None
    simulation: SimulationSettings = Field(default_factory=SimulationSettings)
    scenarios: list[Scenario] = Field(min_length=1)
    controllers: list[ControllerEntry] = Field(min_length=1)
    sweep: Sweep | None = None
    paper_values: list[PaperValue] = Field(default_factory=list)
    # the clairvoyant energy bound for every run (workbench.studies.bound; one ipopt solve per run)
    bound: bool = False
    information: dict[str, Information] = Field(default_factory=lambda: {"truth": Information()})
    seed: int = Field(default=0, ge=0)
    sensors: str | None = None
    estimator: VSETuning = Field(default_factory=VSETuning)
    # an FMU in place of the built-in plant (workbench.sim.fmu_plant, docs/fmi.md)
    plant: PlantFmuConfig | None = None

    @field_validator("information")
    @classmethod
    def _conditions(cls, information: dict[str, Information]) -> dict[str, Information]:
        if not information:
            raise ValueError("give at least one condition (truth: {} is the default)")
        return information

    @field_validator("scenarios")
    @classmethod
    def _unique(cls, scenarios: list[Scenario]) -> list[Scenario]:
        names = [s.name for s in scenarios]
        if len(set(names)) != len(names):
            raise ValueError(f"scenario names must be unique, got {names}")
        return scenarios
