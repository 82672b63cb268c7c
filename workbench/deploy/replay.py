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

Steps 1 and 2 run on the study's worker pool from its start, beside its runs (a run chosen
before it has ended: one that then does not end ok is replaced by the next choice, prepared
after the runs); step 3 waits for the runs and replays :func:`replay_cores` packages at a time,
one harness per core, nothing else of the workbench beside them.

``workbench bench`` measures the same code on the paper's scenario 2 with more replays and
instruction counts; this is its counterpart for the study in hand.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from controllers.registry import CONTROLLERS
from models.compiled import cache_dir
from models.layout import Input
from workbench.deploy import codegen
from workbench.deploy.targets import DeployError, deployable, generate
from workbench.files import atomic_path, digest
from workbench.studies.estimate import CAR_SETUP_S, WORKER_START_S, Measured, build_s, run_s
from workbench.studies.glance import C_REPLAY_FILE
from workbench.studies.identity import simulation_identity
from workbench.studies.load import RunSpec
from workbench.studies.worker import ecu_model, native_stdout_silenced, simulate, study_controller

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
    # what it took [s]: the package's generation and build (~0 where the cache had it), the
    # run recorded again, the replays: the estimate's calibration
    build_s: float = float("nan")
    record_s: float = float("nan")
    replay_s: float = float("nan")


def replayed_runs(specs: list[RunSpec], ok: set[str] | None = None) -> list[RunSpec]:
    """Per controller and tuning whose family generates C, the run its step is replayed on:
    among its runs without a manoeuvre (those whose ids are in ``ok``, if given: the runs that
    ended ok), the truth condition's where there is one, then the largest deceleration
    demand, then the first seed (the study's order)."""
    families = set(deployable())
    chosen: dict[tuple[str, str], tuple[tuple, RunSpec]] = {}
    for order, spec in enumerate(specs):
        if spec.controller not in families or spec.scenario.manoeuvre is not None:
            continue
        if ok is not None and spec.run_id not in ok:
            continue
        decel = spec.scenario.braking.decel
        rank = (spec.information_name != "truth", -decel, spec.seed, order)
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
        "settings": simulation_identity(spec.simulation),
    }
    return cache_dir() / "packages" / f"{spec.controller}-{digest(key)[:16]}"


def _prepared(spec: RunSpec, trace_path: Path) -> Replayed:
    """Build ``spec``'s package (if the cache has not got it) and record the study's run at
    ``trace_path``; a :class:`Replayed` with what that took, or why it failed (an error is a
    reason, never an exception: the study's results stand without it)."""
    made = Replayed(spec.controller, spec.tuning_name, spec.run_id, spec.scenario.name,
                    spec.information_name)  # fmt: skip
    began = time.perf_counter()
    try:
        folder = package_folder(spec)
        tuning = CONTROLLERS[spec.controller].tuning.model_validate(spec.tuning)
        with _locked(folder), native_stdout_silenced():
            generate(ecu_model(spec), spec.controller, tuning, folder, spec.simulation)
            codegen.build(folder)
        built = time.perf_counter()
        trace = codegen.record(study_controller(spec), lambda recorder: simulate(spec, recorder))
        codegen.write_trace(trace, trace_path)
    except (DeployError, ValueError, RuntimeError, OSError, subprocess.CalledProcessError) as exc:
        return replace(made, reason=f"{type(exc).__name__}: {exc}")
    return replace(made, build_s=built - began, record_s=time.perf_counter() - built)


def _replayed(made: Replayed, spec: RunSpec, trace_path: Path, repeats: int) -> Replayed:
    """``made`` with the package's harness run on the recorded run (unless it failed)."""
    if made.reason:
        return made
    began = time.perf_counter()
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
        replay_s=time.perf_counter() - began,
    )


def replay_cores(jobs: int) -> int:
    """How many harnesses replay at a time: the study's workers, at most one per core this
    process may use (two replays sharing a core would time each other)."""
    return max(1, min(jobs, len(os.sched_getaffinity(0))))


class CColumn:
    """The C column of a study in flight (:func:`c_column`): each deployable controller and
    tuning's package built and run recorded on the study's worker pool from the start, beside
    its runs (on the run :func:`replayed_runs` chooses were every run to end ok); then, once the
    runs are done, :meth:`finish` replays them."""

    def __init__(self, specs: list[RunSpec], folder: Path, pool: Executor | None,
                 progress: Callable[[str], None]) -> None:  # fmt: skip
        self.specs, self.folder, self.progress = specs, folder, progress
        self.started: dict[Path, Future[Replayed]] = {}
        if pool is None:  # prepared at :meth:`finish`, in this process
            return
        for spec in replayed_runs(specs):
            trace = self._trace(spec)
            self.started[trace] = pool.submit(_prepared, spec, trace)
            self.started[trace].add_done_callback(lambda _: progress("recorded"))

    def _trace(self, spec: RunSpec) -> Path:
        """Where ``spec``'s run is recorded for its controller and tuning (two tuning names
        that resolve alike share a run id, not a recording)."""
        return self.folder / f"{digest([spec.controller, spec.tuning_name, spec.run_id])}.bin"

    def _made(self, spec: RunSpec) -> Replayed:
        """``spec``'s package built and run recorded: on the pool from the start, else now
        (a run chosen because the first choice did not end ok, or one job)."""
        future = self.started.get(self._trace(spec))
        if future is None:
            made = _prepared(spec, self._trace(spec))
            self.progress("recorded")
            return made
        try:
            return future.result()
        except Exception as exc:  # the worker process itself died
            return Replayed(spec.controller, spec.tuning_name, spec.run_id, spec.scenario.name,
                            spec.information_name, reason=f"worker failed: {exc!r}")  # fmt: skip

    def finish(
        self, ok: set[str], out_dir: Path, jobs: int, repeats: int = REPEATS
    ) -> list[Replayed]:
        """Replay each controller and tuning's package on its chosen run among those that
        ended ok (``ok``: their ids), :func:`replay_cores` harnesses at a time and nothing else
        of the workbench beside them; kept in ``out_dir/c_replay.json``."""
        specs = replayed_runs(self.specs, ok)
        made = [self._made(spec) for spec in specs]

        def replayed(k: int) -> Replayed:
            done = _replayed(made[k], specs[k], self._trace(specs[k]), repeats)
            self.progress("replayed")
            return done

        with ThreadPoolExecutor(max_workers=replay_cores(jobs)) as harnesses:
            done = list(harnesses.map(replayed, range(len(specs))))
        with atomic_path(out_dir / C_REPLAY_FILE) as tmp_file:
            rows = [asdict(r) for r in done]
            tmp_file.write_text(json.dumps({"repeats": repeats, "replayed": rows}, indent=2) + "\n")
        return done


@contextlib.contextmanager
def c_column(
    specs: list[RunSpec], pool: Executor | None, progress: Callable[[str], None]
) -> Iterator[CColumn]:
    """A study's C column begun on ``pool`` (None: built and recorded in this process at
    :meth:`CColumn.finish`), its recordings in a folder of their own while it lasts;
    ``progress`` is told each finished step ("recorded", "replayed")."""
    with tempfile.TemporaryDirectory() as tmp:
        yield CColumn(specs, Path(tmp), pool, progress)


# a package's first build on a machine (its generation, with the 5-s trace recorded, and gcc
# -O2, two at a time) and its C step's mean cost per replayed sample, measured in the compare
# study from a fresh clone with an empty compile cache (sdre 8.8-9.9 s, two-stage 2.7-3.1 s,
# nmpc 26-33 s; 17, 17 and 1150-1530 µs): the estimate's model where this machine has
# measured none (the vse's and the plant's from their `workbench codegen`)
PACKAGE_BUILD_S = {"sdre": 10.0, "two_stage": 3.0, "nmpc": 30.0, "vse": 90.0, "plant": 10.0}
C_SAMPLE_US = {"sdre": 17.0, "two_stage": 17.0, "nmpc": 1500.0, "vse": 30.0, "plant": 20.0}
MADE_S = 0.5  # `make` of a package that is up to date, and its generation's check


def measured_replays(folders: list[Path]) -> dict[str, dict[str, float]]:
    """Per family, what its replays cost on this machine (the ``c_replay.json`` in
    ``folders``): the latest real package build [s] and the median replay cost per sample and
    repeat [µs]."""
    found: dict[str, dict[str, list[float]]] = {}
    files = sorted((f for folder in folders if (f := folder / C_REPLAY_FILE).is_file()),
                   key=lambda f: f.stat().st_mtime)  # fmt: skip
    for path in files:
        stored = json.loads(path.read_text())
        for row in stored.get("replayed", []):
            kind = found.setdefault(row["controller"], {"build_s": [], "sample_us": []})
            if row.get("build_s", 0.0) > 2 * MADE_S:  # a build, not a package found made
                kind["build_s"].append(row["build_s"])
            if row.get("samples") and row.get("replay_s", 0.0) > 0.0:
                per = row["replay_s"] / (row["samples"] * stored.get("repeats", REPEATS))
                kind["sample_us"].append(1e6 * per)
    return {family: {k: (v[-1] if k == "build_s" else float(np.median(v)))
                     for k, v in kinds.items() if v}
            for family, kinds in found.items()}  # fmt: skip


def estimated_replay_s(
    specs: list[RunSpec], jobs: int, measured: Measured | None, folders: list[Path],
    runs_beside: bool = True,
) -> float:  # fmt: skip
    """What the C column adds to a study's wall time [s] (:class:`CColumn` of
    :func:`replayed_runs`, every run assumed ok): each package's build (where the compile
    cache has not got it) and its run recorded again with the controller built (twice: the
    package's and the run's), shared out over ``jobs`` workers with the runs (whose start the
    runs pay, unless there are none, ``runs_beside`` False), then the replays,
    :func:`replay_cores` at a time; at this machine's measured costs where it has them
    (:func:`measured_replays`, ``measured``), else the models above."""
    chosen = replayed_runs(specs)
    if not chosen:
        return 0.0
    c = measured_replays(folders)
    prepare, replays = 0.0, []
    for spec in chosen:
        family = c.get(spec.controller, {})
        made = (package_folder(spec) / "harness").is_file()
        build = MADE_S if made else family.get("build_s", PACKAGE_BUILD_S[spec.controller])
        prepare += build + run_s(spec, measured) + 2 * build_s(spec, measured) + CAR_SETUP_S
        steps = spec.scenario.duration * spec.simulation.controller_rate_hz
        per = family.get("sample_us", C_SAMPLE_US[spec.controller])
        replays.append(REPEATS * steps * per * 1e-6)
    workers = max(1, jobs if runs_beside else min(jobs, len(chosen)))
    start = WORKER_START_S * (workers > 1 and not runs_beside)
    harnesses = min(replay_cores(jobs), len(chosen))
    return prepare / workers + start + max(sum(replays) / harnesses, max(replays))
