"""What a run was, resolved: the record stored with its summary row (``runs/<run_id>.json``,
key ``record``), so that a result carries its provenance whatever happens to the files that
made it."""

from __future__ import annotations

import contextlib
import importlib.metadata
import json
import platform
from pathlib import Path

from models.parameters import ModelParams, load_sensors
from workbench.files import canonical_json, digest
from workbench.studies.load import RunSpec

VERSIONED = ("regen-workbench", "casadi", "numpy", "scipy", "pandas", "pydantic", "osqp",
             "clarabel", "qpsolvers")  # fmt: skip


def _versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in VERSIONED:
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            versions[name] = importlib.metadata.version(name)
    return versions


def _car(label: str, params: ModelParams) -> dict[str, object]:
    """A car as its label, the digest of its parameters and their content."""
    dumped = params.model_dump()
    return {"label": label, "sha256": digest(dumped), "content": json.loads(canonical_json(dumped))}


def run_record(
    spec: RunSpec, params: ModelParams, ecu: ModelParams | None = None
) -> dict[str, object]:
    """What the run was, resolved: the record stored with its row (``runs/<run_id>.json``,
    key ``record``). The car is stored as content with its digest (the file a study named is
    only a label: a file edited later does not change what this run ran), likewise the ECU's
    model (``ecu``) where the condition names one; the sensors and the estimator where a VSE
    runs."""
    record: dict[str, object] = {
        "run_id": spec.run_id,
        "scenario": spec.scenario.model_dump(mode="json"),
        "controller": spec.controller,
        "tuning_name": spec.tuning_name,
        "tuning": spec.tuning,
        "simulation": spec.simulation.model_dump(mode="json"),
        "params": _car(spec.params_label, params),
        "information": {"name": spec.information_name} | spec.information.model_dump(mode="json"),
        "seed": spec.seed,
        "bound": spec.bound,
        "versions": _versions(),
    }
    if spec.information.controller_params and ecu is not None:
        record["controller_params"] = _car(spec.information.controller_params, ecu)
    if spec.information.uses_estimator:
        record["sensors"] = (spec.sensors or load_sensors()).model_dump(mode="json")
        record["estimator"] = spec.estimator.model_dump(mode="json")
    if spec.plant is not None:  # an FMU in place of the built-in plant: its file and content
        record["plant"] = {"fmu": str(spec.plant.path), "sha256": spec.plant.sha256,
                           "map": spec.plant.map.model_dump()}  # fmt: skip
    return record


def stored_record(run_id: str, runs_dir: Path) -> dict[str, object] | None:
    """The resolved record of a stored run (None for a run without one)."""
    path = runs_dir / f"{run_id}.json"
    return json.loads(path.read_text()).get("record") if path.is_file() else None
