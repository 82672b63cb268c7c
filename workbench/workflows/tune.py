"""Tuning every family at equal effort, as a workflow: :func:`plan` (knobs, evaluations, the
most runs, the estimate), :func:`execute` (the search, the clairvoyant frontier, the held-out
studies, the report) and its :class:`TuneOutcome`."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from workbench.search.candidates import BatchRunner
from workbench.search.tune import (
    estimated_search_s,
    evaluations_per_family,
    planned_runs,
    run_tune,
    tuned_name,
    tuned_tunings,
)
from workbench.search.tune_file import LoadedTune, load_tune
from workbench.studies.estimate import machine_costs, run_s
from workbench.studies.executors import SchedulerError
from workbench.workflows.execution import Execution
from workbench.workflows.progress import Progress, Silent, WorkflowError
from workbench.workflows.study import bench_or_default, c_times

# one frontier problem by ipopt: 15-20 s for a 6-s braking phase (measured, issue 23)
FRONTIER_SOLVE_S = 20.0


@dataclass(frozen=True)
class TunePlan:
    """What :func:`execute` will do, and what its search and frontier should cost here (the
    held-out runs come after and are not in the estimate)."""

    loaded: LoadedTune
    execution: Execution
    c_times: dict[str, dict] | None
    max_runs: int
    estimated_wall_s: float

    def headline(self) -> str:
        """One line: the tune, its size and the estimate."""
        tune, where = self.loaded.tune, self.execution
        return (f"tune {tune.name}: {len(tune.families)} families x "
                f"{evaluations_per_family(self.loaded)} evaluations x "
                f"{len(self.loaded.scenarios)} scenarios, at most {self.max_runs} runs, "
                f"{len(tune.held_out)} held-out studies -> {where.out_dir} (search and "
                f"frontier: estimate {self.estimated_wall_s:.0f} s with {where.workers}; held-out "
                "runs after; runs done already are not run again)")  # fmt: skip

    def as_dict(self) -> dict[str, object]:
        """The plan as ``--dry-run`` prints it."""
        loaded = self.loaded
        return {"families": {f: list(k) for f, k in loaded.knobs.items()},
                "evaluations_per_family": evaluations_per_family(loaded),
                "max_runs": self.max_runs,
                "frontier_problems": len(loaded.scenarios) * len(loaded.tune.budgets),
                "estimated_wall_s": round(self.estimated_wall_s, 1)}  # fmt: skip


@dataclass(frozen=True)
class TuneOutcome:
    """The tune's report, its wall time and the tuned tunings per family and budget."""

    report: Path
    wall_s: float
    tunings: dict[str, dict[str, dict]]


def plan(
    tune_file: Path | str,
    out: Path | str | None = None,
    jobs: int = 2,
    executor: str = "local",
    scheduler: str | None = None,
    bench: Path | str | None = None,
) -> TunePlan:
    """The plan of the tune ``tune_file`` into ``out`` (default: the tune's output folder)."""
    times = c_times(bench_or_default(Path(bench) if bench is not None else None))
    loaded = load_tune(Path(tune_file))
    out_dir = Path(out) if out is not None else loaded.output
    execution = Execution.checked(out_dir, jobs, executor, scheduler)
    measured = machine_costs(out_dir)

    def runs_s(specs: list) -> float:
        return sum(run_s(spec, measured) for spec in specs)

    estimate = estimated_search_s(loaded, jobs, runs_s)
    estimate += FRONTIER_SOLVE_S * len(loaded.scenarios) * len(loaded.tune.budgets)
    return TunePlan(loaded, execution, times, planned_runs(loaded), estimate)


def _held_out(plan: TunePlan, tunings: dict, progress: Progress) -> pd.DataFrame:
    """The tuned tunings, untouched, on every held-out study: ``held_out.csv``'s rows."""
    from workbench.search.held_out import HELD_OUT_COLUMNS, held_out_frame, held_out_studies

    budgets = {tuned_name(b): b for b in plan.loaded.tune.budgets}
    frames, where = [], plan.execution
    for study in held_out_studies(plan.loaded, tunings, where.out_dir / "held_out"):
        progress.note(f"held out: {study.study.name}, {len(study.runs)} runs")
        batch = BatchRunner(where.out_dir / "held_out" / study.path.stem, where.jobs,
                            where.executor, where.scheduler)  # fmt: skip
        frames.append(held_out_frame(batch([study.runs])[0], study.path.stem, budgets))
    return pd.concat(frames) if frames else pd.DataFrame(columns=HELD_OUT_COLUMNS)


def execute(plan: TunePlan, progress: Progress | None = None) -> TuneOutcome:
    """Search every family and budget, solve the frontier, run the held-out studies and write
    the tune's files (resuming from its stored runs)."""
    from workbench.search.frontier import frontier
    from workbench.search.tune_report import write_tune

    progress, where = progress or Silent(), plan.execution
    started = time.perf_counter()
    try:
        advance = progress.task("tuning", plan.max_runs)
        batch = BatchRunner(where.out_dir / "evaluations", where.jobs, where.executor,
                            where.scheduler, lambda _: advance())  # fmt: skip
        result = run_tune(plan.loaded, batch)
        progress.note("frontier: the clairvoyant bound at every scenario and budget")
        runs_dir = where.out_dir / "evaluations" / "runs"
        edge = frontier(plan.loaded, runs_dir, where.out_dir / "frontier")
        tunings = tuned_tunings(plan.loaded, result)
        held = _held_out(plan, tunings, progress)
    except SchedulerError as exc:
        raise WorkflowError(f"scheduler {where.scheduler}: {exc}") from None
    except OSError as exc:
        raise WorkflowError(f"cannot write the tune to {where.out_dir}: {exc}") from None
    wall = time.perf_counter() - started
    report = write_tune(plan.loaded, result, edge, held, where.out_dir, plan.c_times, wall)
    return TuneOutcome(report, wall, tunings)
