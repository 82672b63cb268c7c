"""The one path by which a search evaluates its candidates: each candidate a group of ordinary
study runs (content-addressed, so a killed search resumes: the seeded optimiser asks for the
same candidates again and finds their runs done), a batch of candidates one call of the study
executor (local processes or Dask), each candidate's summary rows handed back in its order."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from workbench.studies.executors import Executor
from workbench.studies.load import RunSpec
from workbench.studies.runner import run_all


@dataclass
class BatchRunner:
    """Runs batches of candidates into ``out_dir`` (its ``runs/`` and a ``summary.csv`` of the
    last batch) on ``jobs`` workers of ``executor``; ``on_run`` sees every run's row."""

    out_dir: Path
    jobs: int
    executor: Executor = "local"
    scheduler: str | None = None
    on_run: Callable[[dict], None] | None = None

    def __call__(self, groups: list[list[RunSpec]]) -> list[pd.DataFrame]:
        """Every group's summary rows (the runs in the group's order), all run as one batch.

        The runs go out interleaved, every group's first run before any group's second: a new
        tuning's controller is compiled by the worker that first runs it (cached on disk by
        its source), so its other runs, dispatched later, find it built instead of two workers
        compiling the same code at once."""
        order = sorted(
            ((k, g) for g, group in enumerate(groups) for k in range(len(group))),
            key=lambda kg: (kg[0], kg[1]),
        )
        specs = [groups[g][k] for k, g in order]
        summary = run_all(specs, self.out_dir, self.jobs, self.on_run, self.executor,
                          self.scheduler)  # fmt: skip
        where = {kg: i for i, kg in enumerate(order)}
        return [
            summary.iloc[[where[(k, g)] for k in range(len(group))]].reset_index(drop=True)
            for g, group in enumerate(groups)
        ]
