"""Where and how a workflow's runs execute: the output folder, the workers and the executor,
checked once for every workflow that runs study runs."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import get_args

from workbench.studies.executors import Executor
from workbench.workflows.progress import WorkflowError


@dataclass(frozen=True)
class Execution:
    """The output folder, ``jobs`` workers of ``executor`` (and the Dask ``scheduler``)."""

    out_dir: Path
    jobs: int
    executor: Executor
    scheduler: str | None

    @classmethod
    def checked(cls, out_dir: Path, jobs: int, executor: str, scheduler: str | None) -> Execution:
        """The execution, with ``executor`` one the workbench has (and ``scheduler`` only with
        dask); WorkflowError otherwise."""
        if executor not in get_args(Executor):
            allowed = " and ".join(map(repr, get_args(Executor)))
            raise WorkflowError(f"executor {executor!r}: allowed are {allowed}.")
        if scheduler is not None and executor != "dask":
            raise WorkflowError("a scheduler needs the dask executor.")
        return cls(out_dir, jobs, "dask" if executor == "dask" else "local", scheduler)

    @property
    def workers(self) -> str:
        """``"2 jobs"``: the estimate's phrase."""
        return f"{self.jobs} job{'s' if self.jobs > 1 else ''}"
