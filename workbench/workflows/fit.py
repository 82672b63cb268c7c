"""Calibrating a study's unknowns, as a workflow: :func:`plan` (the parameters, the rows, the
most runs, the estimate), :func:`execute` (CMA-ES over candidates run as study runs, the
report) and its :class:`FitOutcome`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from workbench.search.fit_file import LoadedFit
from workbench.search.fit_load import load_fit
from workbench.search.fitting import Evaluator, FitResult, estimated_fit_s, planned_runs, run_fit
from workbench.studies.estimate import machine_costs, measured_costs
from workbench.studies.executors import SchedulerError
from workbench.workflows.execution import Execution
from workbench.workflows.progress import Progress, Silent, WorkflowError


@dataclass(frozen=True)
class FitPlan:
    """What :func:`execute` will do, and what it should cost here."""

    loaded: LoadedFit
    execution: Execution
    max_runs: int
    estimated_wall_s: float

    def headline(self) -> str:
        """One line: the fit, its size and the estimate."""
        where = self.execution
        return (f"fit {self.loaded.fit.name}: {len(self.loaded.names)} parameters, "
                f"{len(self.loaded.rows)} target rows, at most {self.max_runs} runs -> "
                f"{where.out_dir} (estimate {self.estimated_wall_s:.0f} s with {where.workers}; "
                "runs done already are not run again)")  # fmt: skip

    def as_dict(self) -> dict[str, object]:
        """The plan as ``--dry-run`` prints it."""
        return {"parameters": self.loaded.names, "rows": len(self.loaded.rows),
                "max_runs": self.max_runs,
                "estimated_wall_s": round(self.estimated_wall_s, 1)}  # fmt: skip


@dataclass(frozen=True)
class FitOutcome:
    """The fit's result (every evaluation, the best, the sensitivities) and its report."""

    loaded: LoadedFit
    result: FitResult
    report: Path

    def objective(self) -> float:
        """The best candidate's objective."""
        assert self.result.best is not None  # run_fit sets it
        return self.result.best.objective

    def fitted(self) -> list[tuple[str, float, float, float]]:
        """Per free parameter: its study value, its fitted value and its local 1-sigma."""
        best, sensitivity = self.result.best, self.result.sensitivity_best
        assert best is not None and sensitivity is not None  # run_fit sets both
        defaults = self.loaded.default_values()
        return [(name, defaults[name], best.values[name], sensitivity.sigma[name])
                for name in self.loaded.names]  # fmt: skip


def plan(
    fit_file: Path | str,
    out: Path | str | None = None,
    jobs: int = 2,
    executor: str = "local",
    scheduler: str | None = None,
) -> FitPlan:
    """The plan of the fit ``fit_file`` into ``out`` (default: the fit's output folder)."""
    loaded = load_fit(Path(fit_file))
    out_dir = Path(out) if out is not None else loaded.output
    execution = Execution.checked(out_dir, jobs, executor, scheduler)
    own = measured_costs([out_dir / "evaluations"])  # this fit's new cars, where it ran before
    estimate = estimated_fit_s(loaded, jobs, machine_costs(out_dir), own)
    return FitPlan(loaded, execution, planned_runs(loaded), estimate)


def execute(plan: FitPlan, progress: Progress | None = None) -> FitOutcome:
    """Run the fit (resuming from its stored runs) and write its files."""
    from workbench.search.fit_report import write_fit

    progress, where = progress or Silent(), plan.execution
    advance = progress.task("fitting", plan.max_runs)
    evaluate = Evaluator(plan.loaded, where.out_dir, where.jobs, where.executor, where.scheduler,
                         lambda _: advance())  # fmt: skip
    try:
        result = run_fit(plan.loaded, evaluate)
    except SchedulerError as exc:
        raise WorkflowError(f"scheduler {where.scheduler}: {exc}") from None
    except OSError as exc:
        raise WorkflowError(f"cannot write the fit to {where.out_dir}: {exc}") from None
    return FitOutcome(plan.loaded, result, write_fit(plan.loaded, result, where.out_dir))
