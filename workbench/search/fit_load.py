"""Reading a fit file: its ``extends`` chain, its study, its targets (the study's published
values or a CSV of measured ones), the rows they hold and the runs each row needs; one
paragraph (:class:`~workbench.search.fit_file.FitError`) for what is wrong."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd
import yaml
from pydantic import ValidationError

from controllers.registry import CONTROLLERS
from models.config_file import (
    merged,
    read_mapping,
    validation_detail,
)
from models.parameters import (
    ParameterError,
)
from workbench.search.fit_file import (
    ROW_KEYS,
    Fit,
    FitError,
    LoadedFit,
    TargetRow,
)
from workbench.studies.load import (
    LoadedStudy,
    RunSpec,
    StudyError,
    load_study,
    study_file,
)


def _read(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The fit file's mapping, with the file it ``extends`` underneath (mapping by mapping)."""
    label = str(path)
    data = read_mapping(path, FitError, "fit")
    base = data.pop("extends", None)
    if base is None:
        return data
    base_path = (path.parent / str(base)).resolve()
    if base_path in seen:
        raise FitError(f"{label}: 'extends' = {base!r} extends itself (through {seen[-1]}).")
    under = _read(base_path, (*seen, path.resolve()))
    # the study is named relative to the file that names it
    if "study" in under and "study" not in data:
        under["study"] = str((base_path.parent / under["study"]).resolve())
    out = merged(under, data)
    # a parameter the extended fit frees, set to null here, is held at the study's value; a
    # reading it fixes, set to null here, is no longer fixed (and may be freed)
    for key in ("parameters", "fixed"):
        if isinstance(out.get(key), dict):
            out[key] = {k: v for k, v in out[key].items() if v is not None}
    return out


def _target_frame(fit: Fit, loaded: LoadedStudy, path: Path, label: str) -> pd.DataFrame:
    if fit.targets.source == "paper_values":
        if not loaded.study.paper_values:
            raise FitError(
                f"{label}: 'targets.source' = 'paper_values', but the study "
                f"{loaded.path} has no paper_values; name a CSV file instead."
            )
        return pd.DataFrame([v.model_dump() for v in loaded.study.paper_values])
    csv = (path.parent / fit.targets.source).resolve()
    if not csv.is_file():
        raise FitError(
            f"{label}: 'targets.source' = {fit.targets.source!r}: no such file "
            f"({csv}); give 'paper_values' or a CSV of measured metrics."
        )
    frame = pd.read_csv(csv)
    missing = [k for k in ROW_KEYS if k not in frame.columns]
    if missing:
        raise FitError(
            f"{label}: 'targets.source' = {fit.targets.source!r} has no column "
            f"{missing[0]!r}; it needs columns {list(ROW_KEYS)} and the metrics."
        )
    return frame


def _rows(fit: Fit, loaded: LoadedStudy, frame: pd.DataFrame, label: str) -> list[TargetRow]:
    for metric in fit.targets.metrics:
        if metric not in frame.columns:
            have = [c for c in frame.columns if c not in ROW_KEYS]
            raise FitError(
                f"{label}: 'targets.metrics.{metric}': the targets have no such "
                f"column; they have {have}."
            )
    for column, names in fit.targets.holdout.items():
        unknown = sorted(set(names) - {str(v) for v in frame[column]})
        if unknown:
            raise FitError(
                f"{label}: 'targets.holdout.{column}' names {unknown[0]!r}, which no target row "
                f"has; the rows' {column} values are {sorted({str(v) for v in frame[column]})}."
            )
    unplayed = sorted(set(fit.targets.tuning_for) - {str(v) for v in frame["tuning"]})
    if unplayed:
        raise FitError(
            f"{label}: 'targets.tuning_for.{unplayed[0]}': no target row has that tuning; the "
            f"rows' tunings are {sorted({str(v) for v in frame['tuning']})}."
        )
    rows = []
    for record in frame.to_dict("records"):
        key = {k: str(record[k]) for k in ROW_KEYS}
        held = bool(fit.targets.holdout) and all(
            key[k] in names for k, names in fit.targets.holdout.items()
        )
        values = {m: float(record[m]) for m in fit.targets.metrics}
        tuning = key["tuning"]
        rows.append(
            TargetRow(
                key["scenario"],
                key["controller"],
                tuning,
                fit.targets.tuning_for.get(tuning, tuning),
                values,
                held,
            )
        )
    if all(row.held_out for row in rows):
        raise FitError(
            f"{label}: 'targets.holdout' = {dict(fit.targets.holdout)} holds out "
            f"every one of the {len(rows)} target rows; leave some to fit on."
        )
    return rows


def _base_runs(rows: list[TargetRow], loaded: LoadedStudy, label: str) -> list[RunSpec]:
    truth = [r for r in loaded.runs if r.information_name == next(iter(loaded.study.information))]
    by_key = {(r.scenario.name, r.controller, r.tuning_name): r for r in truth}
    runs = []
    for row in rows:
        run = by_key.get((row.scenario, row.controller, row.played_by))
        if run is None:
            have = sorted({" / ".join(k) for k in by_key})
            played = f" (played by {row.played_by})" if row.played_by != row.tuning else ""
            raise FitError(
                f"{label}: target row {row.key}{played}: the study {loaded.path} "
                f"has no such run; its runs are {have}."
            )
        runs.append(run)
    return runs


def load_fit(path: Path | str) -> LoadedFit:
    """Read and validate a fit file and its study. Raises :class:`FitError`."""
    path = Path(path)
    label = str(path)
    data = _read(path)
    try:
        fit = Fit.model_validate(data)
    except ValidationError as exc:
        raise FitError(f"{label}: {validation_detail(exc, data)}") from None
    study_path = (path.parent / fit.study).resolve()
    try:
        loaded = load_study(study_path)
    except (StudyError, ParameterError) as exc:
        raise FitError(f"{label}: 'study' = {fit.study!r}: {exc}") from None
    override: dict[str, Any] = {}
    params_file = study_file(study_path, str(study_path), "params", loaded.study.params)
    if params_file is not None:
        override = yaml.safe_load(Path(params_file).read_text()) or {}
    rows = _rows(fit, loaded, _target_frame(fit, loaded, path, label), label)
    base = _base_runs(rows, loaded, label)
    result = LoadedFit(fit, path, loaded, rows, base, override)
    for name, p in fit.parameters.items():
        found, value = result.current(name)
        if not found or not isinstance(value, int | float) or isinstance(value, bool):
            what = "have no such field" if not found else f"hold {value!r}, not a number"
            raise FitError(
                f"{label}: 'parameters.{name}.path' = {p.path!r}: the target rows' "
                f"runs {what}; a path names a numeric field of the scenario, the "
                "tuning, the simulation or the parameter files."
            )
    for path in fit.fixed:
        if not result.at(path)[0]:
            raise FitError(
                f"{label}: 'fixed.{path}': the target rows' runs have no such field; a path "
                "names a field of the scenario, the tuning, the simulation or the parameter "
                "files."
            )
    try:  # the candidates at the bounds must be valid runs (a bound outside a field's range)
        for corner in (0.0, 1.0):
            for spec in result.specs({n: p.from_unit(corner) for n, p in fit.parameters.items()}):
                CONTROLLERS[spec.controller].tuning.model_validate(spec.tuning)
    except (ValidationError, ParameterError, ValueError) as exc:
        detail = exc.errors()[0]["msg"] if isinstance(exc, ValidationError) else str(exc)
        raise FitError(
            f"{label}: 'parameters' and 'fixed': a candidate at the bounds is not a valid run "
            f"({detail}); narrow the bounds, or fix a value, to the field's allowed range."
        ) from None
    return result
