"""The C column of a study's report: each deployable controller and tuning's generated C step,
replayed on one of the study's own runs.

For every controller and tuning of a study whose step generates C (a family of
:func:`workbench.deploy.targets.deployable` with a tuning it can generate: not the baselines,
not a two-stage on OSQP or Clarabel, not an NMPC on ipopt):

1. its C package is written and built once per machine (under the compile cache,
   ``packages/``, recorded on the trace scenario as ``workbench codegen`` writes it);
2. one of the study's runs of that controller and tuning is simulated again with the step's
   calls recorded: the truth condition's where the study has one, the largest deceleration
   demand, the first seed (a run is deterministic, so this is the study's own run);
3. the package's harness replays those calls :data:`REPEATS` times: per sample the fastest
   replay (what an ECU's budget is judged by; a single replay's maximum on a shared machine
   measures the operating system as much as the code), then its median and maximum [µs], and
   the largest relative difference of the C's results from the Python step's.

``workbench bench`` measures the same code on the paper's scenario 2 with more replays and
instruction counts; this is its counterpart for the study in hand.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import multiprocessing
import subprocess
import tempfile
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import pandas as pd

from controllers.registry import CONTROLLERS
from models.compiled import cache_dir
from models.layout import Input
from workbench.deploy import codegen
from workbench.deploy.targets import DeployError, deployable, generate
from workbench.files import atomic_path, digest
from workbench.studies.glance import C_REPLAY_FILE
from workbench.studies.load import LoadedStudy, RunSpec
from workbench.studies.runner import (
    ecu_model,
    native_stdout_silenced,
    simulate,
    study_controller,
)

REPEATS = 3


@dataclass(frozen=True)
class Replayed:
    """One controller and tuning's C step on the study's run ``run_id``: the per-sample fastest
    of the replays, median and maximum [µs]; the largest relative difference from the Python
    step's (``within``: inside the package's tolerance) and of its torques [N m]; or
    ``reason`` where it could not be measured."""

    controller: str
    tuning: str
    run_id: str
    scenario: str
    information: str
    samples: int = 0
    median_us: float = float("nan")
    max_us: float = float("nan")
    max_rel_error: float = float("nan")
    max_torque_error_Nm: float = float("nan")
    within: bool = False
    reason: str = ""


def replayed_runs(loaded: LoadedStudy, summary: pd.DataFrame) -> list[RunSpec]:
    """Per controller and tuning whose family generates C, the run its step is replayed on:
    among its ``ok`` runs without a manoeuvre, the truth condition's where there is one, then
    the largest deceleration demand, then the first seed (the study's order)."""
    by_id = {spec.run_id: spec for spec in loaded.runs}
    ok = summary[summary["status"] == "ok"]
    if "manoeuvre" in ok.columns:
        ok = ok[ok["manoeuvre"].isna()]
    families = set(deployable())
    chosen: dict[tuple[str, str], tuple[tuple, RunSpec]] = {}
    for order, row in enumerate(ok.to_dict("records")):
        spec = by_id.get(str(row["run_id"]))
        if spec is None or spec.controller not in families:
            continue
        rank = (spec.information_name != "truth", -float(row["decel_cmd"]), spec.seed, order)
        key = (spec.controller, spec.tuning_name)
        if key not in chosen or rank < chosen[key][0]:
            chosen[key] = (rank, spec)
    return [spec for _, spec in chosen.values()]


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """One process at a time writes and builds ``folder`` (studies and tests run side by
    side on one compile cache)."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    with open(folder.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def package_folder(spec: RunSpec) -> Path:
    """Where the package of ``spec``'s controller, tuning, ECU model and sample is kept."""
    key = {
        "controller": spec.controller,
        "tuning": CONTROLLERS[spec.controller].tuning.model_validate(spec.tuning).model_dump(),
        "ecu": spec.controller_params_sha256 or spec.params_sha256,
        "settings": spec.simulation.model_dump(mode="json"),
    }
    return cache_dir() / "packages" / f"{spec.controller}-{digest(key)[:16]}"


def _prepared(spec: RunSpec, trace_path: Path) -> str:
    """Build ``spec``'s package (if the cache has not got it) and record the study's run at
    ``trace_path``: "" when done, else why not (an error is a reason, never an exception: the
    study's results stand without it)."""
    try:
        folder = package_folder(spec)
        tuning = CONTROLLERS[spec.controller].tuning.model_validate(spec.tuning)
        with _locked(folder), native_stdout_silenced():
            generate(ecu_model(spec), spec.controller, tuning, folder, spec.simulation)
            codegen.build(folder)
        trace = codegen.record(study_controller(spec), lambda recorder: simulate(spec, recorder))
        codegen.write_trace(trace, trace_path)
    except (DeployError, ValueError, RuntimeError, OSError, subprocess.CalledProcessError) as exc:
        return f"{type(exc).__name__}: {exc}"
    return ""


def _replayed(spec: RunSpec, trace_path: Path, reason: str, repeats: int) -> Replayed:
    """The package's harness on the recorded run (or the reason it was not recorded)."""
    made = Replayed(spec.controller, spec.tuning_name, spec.run_id, spec.scenario.name,
                    spec.information_name, reason=reason)  # fmt: skip
    if reason:
        return made
    try:
        report = codegen.check(package_folder(spec), repeats, trace_path)
    except (RuntimeError, OSError, ValueError) as exc:
        return replace(made, reason=f"{type(exc).__name__}: {exc}")
    fastest, errors = report["us_min"], report["max_abs_error"]
    return replace(
        made,
        samples=int(report["steps"]),
        median_us=float(fastest["median"]),
        max_us=float(fastest["max"]),
        max_rel_error=float(report["max_rel_error"]),
        max_torque_error_Nm=float(max(errors[: Input.size()])),  # every step's first result
        within=bool(report["ok"]),
    )


def replay_study(
    specs: list[RunSpec],
    out_dir: Path,
    jobs: int = 1,
    progress: Callable[[str], None] | None = None,
    repeats: int = REPEATS,
) -> list[Replayed]:
    """Each of ``specs`` (:func:`replayed_runs`): the packages built and the runs recorded on
    ``jobs`` processes, then the harness replays one at a time (nothing else of the workbench
    running beside them); kept in ``out_dir/c_replay.json`` for the report's at-a-glance
    table. ``progress`` is told each finished step ("recorded", "replayed")."""
    with tempfile.TemporaryDirectory() as tmp:
        paths = [Path(tmp) / f"{i}.bin" for i in range(len(specs))]
        reasons = [""] * len(specs)
        if jobs <= 1:
            for i, (spec, path) in enumerate(zip(specs, paths, strict=True)):
                reasons[i] = _prepared(spec, path)
                if progress is not None:
                    progress("recorded")
        else:
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
                jobs_of = enumerate(zip(specs, paths, strict=True))
                futures = {pool.submit(_prepared, spec, path): i for i, (spec, path) in jobs_of}
                for future in as_completed(futures):
                    try:
                        reasons[futures[future]] = future.result()
                    except Exception as exc:  # the worker process itself died
                        reasons[futures[future]] = f"worker failed: {type(exc).__name__}: {exc}"
                    if progress is not None:
                        progress("recorded")
        done = []
        for spec, path, reason in zip(specs, paths, reasons, strict=True):
            done.append(_replayed(spec, path, reason, repeats))
            if progress is not None:
                progress("replayed")
    with atomic_path(out_dir / C_REPLAY_FILE) as tmp_file:
        rows = [asdict(r) for r in done]
        tmp_file.write_text(json.dumps({"repeats": repeats, "replayed": rows}, indent=2) + "\n")
    return done
