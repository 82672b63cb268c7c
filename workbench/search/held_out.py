"""A tune's held-out evaluation: the tuned tunings, untouched, on studies they were not tuned on
(their scenarios and information conditions, a stated subset of their seeds).

Each held-out study is written as an ordinary study file, ``held_out/<study>.yaml`` in the
tune's folder (its controllers replaced by the baselines and the tuned tunings, the files it
names made absolute, its seed axis replaced where the tune names seeds, no bound), and run as
any study is; ``held_out.csv`` holds its rows, each with the budget its tuning was tuned for
and whether the run kept it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from models.config_file import read_mapping
from workbench.files import atomic_path
from workbench.search.tune_file import HeldOut, LoadedTune, TuneError, absolute_path
from workbench.studies.load import LoadedStudy, load_study

HELD_OUT_COLUMNS = ["study", "scenario", "information", "seed", "controller", "tuning",
                    "budget_m", "status", "reason", "recuperated_energy_J", "max_deviation_m",
                    "keeps_budget", "run_id"]  # fmt: skip


def held_out_mapping(
    loaded: LoadedTune, entry: HeldOut, tunings: dict[str, dict[str, dict]]
) -> dict[str, Any]:
    """The held-out study: ``entry``'s study with the baselines and ``tunings`` (family ->
    tuned name -> values) as its controllers."""
    source_path = (loaded.path.parent / entry.study).resolve()
    data = dict(read_mapping(source_path, TuneError, "study"))
    folder = source_path.parent
    for key in ("params", "sensors"):
        if data.get(key) is not None:
            data[key] = absolute_path(data[key], folder)
    information = {}
    for name, condition in (data.get("information") or {}).items():
        condition = dict(condition or {})
        if condition.get("controller_params") is not None:
            condition["controller_params"] = absolute_path(condition["controller_params"], folder)
        information[name] = condition
    if information:
        data["information"] = information
    controllers: list[dict[str, Any]] = [{"name": name} for name in loaded.tune.baselines]
    controllers += [{"name": f, "tunings": t} for f, t in tunings.items() if t]
    data |= {"name": f"{loaded.tune.name}_held_out_{data.get('name', source_path.stem)}",
             "controllers": controllers, "bound": False}  # fmt: skip
    data.pop("paper_values", None)
    data.pop("output", None)
    if entry.seeds is not None:
        sweep = dict(data.get("sweep") or {})
        sweep["axes"] = dict(sweep.get("axes") or {}) | {"seed": list(entry.seeds)}
        data["sweep"] = sweep
    return data


def held_out_studies(
    loaded: LoadedTune, tunings: dict[str, dict[str, dict]], folder: Path
) -> list[LoadedStudy]:
    """Write every held-out study file into ``folder`` and load it."""
    studies = []
    for entry in loaded.tune.held_out:
        data = held_out_mapping(loaded, entry, tunings)
        path = folder / f"{Path(entry.study).stem}.yaml"
        with atomic_path(path) as tmp:
            tmp.write_text(yaml.safe_dump(data, sort_keys=False))
        studies.append(load_study(path))
    return studies


def held_out_frame(summary: pd.DataFrame, study: str, budgets: dict[str, float]) -> pd.DataFrame:
    """The held-out rows of one study's ``summary`` (its tunings' budgets from ``budgets``,
    tuned name -> budget; baselines have none)."""
    frame = summary.assign(study=study, budget_m=summary["tuning"].map(budgets))
    keeps = [
        bool(status == "ok" and math.isfinite(b) and d <= b)
        if isinstance(b, float) and math.isfinite(b) else None
        for status, b, d in zip(frame.status, frame.budget_m, frame.max_deviation_m, strict=True)
    ]  # fmt: skip
    return frame.assign(keeps_budget=pd.Series(keeps, index=frame.index, dtype=object))[
        HELD_OUT_COLUMNS
    ]
