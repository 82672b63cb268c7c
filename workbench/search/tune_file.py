"""Tune files: which families to tune over which training scenarios, at which deviation budgets,
with what search effort, and where the tuned tunings are tried afterwards.

A tune YAML holds ``name``, optional ``description`` and ``output`` (default
``results/tune/<name>``), the training scenarios (``study``: a study file whose scenarios,
simulation and car it takes; or ``scenarios`` with optional ``simulation`` and ``params``, as a
study gives them), ``budgets`` (the deviation ladder [m]), ``families`` (family -> its start
tuning, as a study's tunings entry, and optionally the knobs of its tuning space to free, each
with narrower bounds), ``baselines`` (families with nothing to tune, run as points),
``search`` (:class:`Search`), ``hand_picked`` (a study whose tunings of the tuned families are
shown beside the fronts) and ``held_out`` (studies the tuned tunings run on, untouched).

Every family's tuning space is declared on its :class:`~controllers.registry.ControllerSpec`
(``workbench list --tunings FAMILY``). A bad file raises :class:`TuneError`: one paragraph
naming the file, the key, the value and what is allowed; nothing is written.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, ValidationError, field_validator, model_validator

from controllers.base import TuningRange
from controllers.registry import CONTROLLERS
from models.config_file import ConfigError, get_path, read_mapping, set_path, validation_detail
from workbench.config import Strict
from workbench.studies.load import (
    LoadedStudy,
    RunSpec,
    StudyError,
    study_from_mapping,
)

FRONTIER_PROFILE = "friction_only"  # whose speed profile the frontier's problems hold
START = "start"  # the tuning name of a family's start in the training runs


class TuneError(ConfigError):
    """A tune file cannot be read or does not describe a valid tune."""


class Knob(Strict):
    """A knob of the family's tuning space to free, optionally over narrower bounds."""

    bounds: tuple[float, float] | None = None

    @model_validator(mode="after")
    def _ordered(self) -> Knob:
        if self.bounds is not None and not self.bounds[0] < self.bounds[1]:
            lo, hi = self.bounds
            raise ValueError(f"bounds [{lo}, {hi}]: the lower bound must be below the upper")
        return self


class FamilyEntry(Strict):
    """One family to tune: where the search starts and which knobs it frees (default: the
    family's whole tuning space)."""

    start: dict[str, Any] = Field(
        default_factory=dict,
        description="the start tuning, as a study's tunings entry ({preset: NAME, field: value})",
    )
    free: dict[str, Knob] | None = Field(
        default=None, description="knob -> {} or {bounds: [lo, hi]}; default every knob"
    )

    @field_validator("free", mode="before")
    @classmethod
    def _listed(cls, free: Any) -> Any:
        return {key: {} for key in free} if isinstance(free, list) else free


class Search(Strict):
    """One CMA-ES per family and budget, tightest budget first, each started from the family's
    best point so far at that budget: ``population`` candidates a generation, ``generations``
    per budget, then ``bisections`` steps along the budget's edge, so every family gets
    budgets x (generations x population + bisections) evaluations and its start."""

    population: int = Field(default=8, ge=2, le=1000)
    generations: int = Field(default=3, ge=1, le=1000)
    sigma0: float = Field(
        default=0.3, gt=0.0, le=1.0, description="initial step, a fraction of each range"
    )
    bisections: int = Field(
        default=3,
        ge=0,
        le=100,
        description="evaluations per budget after CMA-ES, halving the gap to the budget's edge",
    )
    seed: int = Field(default=1, ge=1)


class HeldOut(Strict):
    """A study the tuned tunings run on untouched (its scenarios and conditions); ``seeds``
    replaces its seed axis (a stated subset)."""

    study: str
    seeds: list[Annotated[int, Field(ge=0)]] | None = Field(default=None, min_length=1)


class Tune(Strict):
    """A tune file, validated."""

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")
    description: str = ""
    output: str | None = None
    study: str | None = None
    scenarios: list[dict[str, Any]] | None = Field(default=None, min_length=1)
    simulation: dict[str, Any] | None = None
    params: str | None = None
    budgets: list[float] = Field(min_length=1)
    families: dict[str, FamilyEntry] = Field(min_length=1)
    baselines: list[str] = Field(default_factory=lambda: ["friction_only", "phased_regen"])
    search: Search = Field(default_factory=Search)
    hand_picked: str | None = None
    held_out: list[HeldOut] = Field(default_factory=list)

    @field_validator("budgets")
    @classmethod
    def _positive(cls, budgets: list[float]) -> list[float]:
        bad = [b for b in budgets if not b > 0.0]
        if bad:
            raise ValueError(f"a deviation budget must be > 0 m, got {bad[0]}")
        if len(set(budgets)) != len(budgets):
            raise ValueError(f"budgets must differ, got {budgets}")
        return sorted(budgets)

    @field_validator("families")
    @classmethod
    def _tunable(cls, families: dict[str, FamilyEntry]) -> dict[str, FamilyEntry]:
        for name in families:
            if name not in CONTROLLERS:
                raise ValueError(f"{name!r} is not a controller family; known: {list(CONTROLLERS)}")
            if not CONTROLLERS[name].space:
                raise ValueError(f"{name!r} has no tuning space; list it under 'baselines'")
        return families

    @field_validator("baselines")
    @classmethod
    def _known(cls, baselines: list[str]) -> list[str]:
        for name in baselines:
            if name not in CONTROLLERS:
                raise ValueError(f"{name!r} is not a controller family; known: {list(CONTROLLERS)}")
        return baselines

    @model_validator(mode="after")
    def _one_source(self) -> Tune:
        if (self.study is None) == (self.scenarios is None):
            raise ValueError("give the training scenarios as 'study' or as 'scenarios', not both")
        if self.study is not None and (self.simulation is not None or self.params is not None):
            raise ValueError("'simulation' and 'params' go with 'scenarios'; a study has its own")
        return self


@dataclass(frozen=True)
class LoadedTune:
    """A validated tune: its file, the training runs (each family's start, the baselines and
    the hand-picked tunings on every training scenario) and each family's free knobs."""

    tune: Tune
    path: Path
    training: LoadedStudy
    knobs: dict[str, dict[str, TuningRange]]  # family -> path -> knob (narrowed)
    hand_picked: dict[str, list[str]]  # family -> the hand-picked tunings' names

    @property
    def output(self) -> Path:
        """The tune's folder: its ``output`` or ``results/tune/<name>``."""
        return Path(self.tune.output) if self.tune.output else Path("results/tune") / self.tune.name

    @property
    def scenarios(self) -> list[str]:
        """The training scenarios' names, in order."""
        return [s.name for s in self.training.study.scenarios]

    def runs(self, family: str, tuning: str) -> list[RunSpec]:
        """The training runs of ``family`` under its tuning named ``tuning``, scenario order."""
        return [r for r in self.training.runs if (r.controller, r.tuning_name) == (family, tuning)]

    def start(self, family: str) -> dict[str, float]:
        """The start tuning's value of each free knob (clipped into the knob's bounds)."""
        tuning = self.runs(family, START)[0].tuning
        out = {}
        for path, knob in self.knobs[family].items():
            lo, hi = knob.bounds
            out[path] = min(max(float(get_path(tuning, path.split("."))[1]), lo), hi)
        return out

    def tuning(self, family: str, values: dict[str, float]) -> dict[str, Any]:
        """The full tuning (validated, as a run holds it) of ``family``'s start with the free
        knobs at ``values``."""
        spec = CONTROLLERS[family]
        tuning: Any = dict(self.runs(family, START)[0].tuning)
        for path, value in values.items():
            number = round(value) if self.knobs[family][path].integer else value
            tuning = set_path(tuning, path.split("."), number)
        return spec.tuning.model_validate(tuning).model_dump(mode="json")

    def specs(self, family: str, values: dict[str, float], label: str) -> list[RunSpec]:
        """The candidate's runs on every training scenario, its tuning named ``label``."""
        tuning = self.tuning(family, values)
        return [
            dataclasses.replace(run, tuning=tuning, tuning_name=label)
            for run in self.runs(family, START)
        ]


def _knobs(tune: Tune, label: str) -> dict[str, dict[str, TuningRange]]:
    out: dict[str, dict[str, TuningRange]] = {}
    for family, entry in tune.families.items():
        spec = CONTROLLERS[family]
        if entry.free is None:
            out[family] = {k.path: k for k in spec.space}
            continue
        chosen = {}
        for path, knob in entry.free.items():
            try:
                full = spec.knob(path)
            except KeyError as exc:
                where = f"'families.{family}.free.{path}'"
                raise TuneError(f"{label}: {where}: {exc.args[0]}.") from None
            if knob.bounds is not None:
                lo, hi = knob.bounds
                if lo < full.bounds[0] or hi > full.bounds[1]:
                    raise TuneError(
                        f"{label}: 'families.{family}.free.{path}.bounds' = [{lo}, {hi}] reaches "
                        f"outside the family's tuning space [{full.bounds[0]}, {full.bounds[1]}]; "
                        "narrow it, or widen the space on the family's ControllerSpec."
                    )
                full = dataclasses.replace(full, bounds=(lo, hi))
            chosen[path] = full
        if not chosen:
            raise TuneError(f"{label}: 'families.{family}.free' is empty; free at least one knob.")
        out[family] = chosen
    return out


def absolute_path(value: str | None, folder: Path) -> str | None:
    """A file a study names (relative to ``folder``) as an absolute path; None stays None."""
    return None if value is None else str((folder / value).resolve())


def _training_mapping(tune: Tune, path: Path, hand: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The training study: baselines, each family's start and its hand-picked tunings."""
    baselines = list(dict.fromkeys([FRONTIER_PROFILE, *tune.baselines]))
    controllers: list[dict[str, Any]] = [{"name": name} for name in baselines]
    for family, entry in tune.families.items():
        controllers.append({"name": family, "tunings": {START: entry.start} | hand.get(family, {})})
    if tune.study is not None:
        study_path = (path.parent / tune.study).resolve()
        source = read_mapping(study_path, TuneError, "study")
        base = {k: source[k] for k in ("scenarios", "simulation", "params") if k in source}
        base["params"] = absolute_path(base.get("params"), study_path.parent)
    else:
        base = {"scenarios": tune.scenarios, "simulation": tune.simulation or {},
                "params": absolute_path(tune.params, path.parent)}  # fmt: skip
    base = {k: v for k, v in base.items() if v is not None}
    return base | {"name": tune.name, "controllers": controllers}


def _hand_picked(tune: Tune, path: Path, label: str) -> dict[str, dict[str, Any]]:
    """family -> the hand-picked study's tunings of it (named as there; 'start' avoided)."""
    if tune.hand_picked is None:
        return {}
    source = read_mapping((path.parent / tune.hand_picked).resolve(), TuneError, "study")
    out: dict[str, dict[str, Any]] = {}
    for entry in source.get("controllers", []):
        family = entry.get("name")
        if family in tune.families:
            tunings = entry.get("tunings") or {"default": {}}
            out[family] = {(f"hand_{n}" if n == START else n): v for n, v in tunings.items()}
    if not out:
        raise TuneError(
            f"{label}: 'hand_picked' = {tune.hand_picked!r} tunes none of the families "
            f"{list(tune.families)}; name a study that does, or leave the key out."
        )
    return out


def load_tune(path: Path | str) -> LoadedTune:
    """Read and validate a tune file and build its training runs. Raises :class:`TuneError`."""
    path = Path(path)
    label = str(path)
    data = read_mapping(path, TuneError, "tune")
    try:
        tune = Tune.model_validate(data)
    except ValidationError as exc:
        raise TuneError(f"{label}: {validation_detail(exc, data)}") from None
    for key, value in [("study", tune.study), ("hand_picked", tune.hand_picked)] + [
        (f"held_out[{i}].study", h.study) for i, h in enumerate(tune.held_out)
    ]:
        if value is not None and not (path.parent / value).resolve().is_file():
            raise TuneError(
                f"{label}: '{key}' = {value!r}: no such file ({(path.parent / value).resolve()})."
            )
    knobs = _knobs(tune, label)
    hand = _hand_picked(tune, path, label)
    try:
        training = study_from_mapping(_training_mapping(tune, path, hand), path, label)
    except StudyError as exc:
        raise TuneError(str(exc)) from None
    loaded = LoadedTune(tune, path, training, knobs, {f: list(t) for f, t in hand.items()})
    for family, chosen in knobs.items():
        corners = [{p: k.from_unit(c) for p, k in chosen.items()} for c in (0.0, 1.0)]
        try:
            for corner in corners:
                loaded.tuning(family, corner)
        except (ValidationError, ValueError) as exc:
            detail = exc.errors()[0]["msg"] if isinstance(exc, ValidationError) else str(exc)
            raise TuneError(
                f"{label}: 'families.{family}': a tuning at the knobs' bounds is not valid "
                f"({detail}); narrow the bounds to the field's allowed range."
            ) from None
    return loaded
