"""``workbench fit``: CMA-ES over a fit file's free parameters, each candidate a batch of study
runs (content-addressed, so a killed fit resumes: the seeded optimiser asks for the same
candidates again and finds their runs done), then the local sensitivity of the targets at the
study's values and at the fit, their rank and each fitted parameter's uncertainty.

Residual of one target metric: sqrt(weight) (ours - target) / n (n: |target| or the metric's
scale, :class:`~workbench.search.fit_file.Metric`); the objective is the sum of the squared
residuals over the rows not held out. A candidate with a failed run scores
:data:`FAILED_OBJECTIVE` and is recorded with the run's reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from workbench.search.candidates import BatchRunner
from workbench.search.fit_file import LoadedFit, TargetRow
from workbench.studies.estimate import (
    CLIENT_START_S,
    WORKER_START_S,
    Measured,
    batch_s,
    build_s,
    config_key,
    run_s,
)
from workbench.studies.executors import Executor
from workbench.studies.load import RunSpec

FAILED_OBJECTIVE = 1e6  # above any objective of finite residuals the fits here meet
SENSITIVITY_STEP = 0.05  # the finite-difference step, as a fraction of each parameter's range
RANK_TOLERANCE = 1e-3  # a singular value below this fraction of the largest counts as zero


@dataclass(frozen=True)
class Evaluation:
    """One candidate: its values, the metrics of every row it ran (None: a failed run), its
    objective over the fitted rows and why it failed ('' if it did not)."""

    values: dict[str, float]
    metrics: dict[str, dict[str, float] | None]  # row key -> metric -> value
    objective: float
    reason: str = ""
    # the runs' summary rows, each under its target row's tuning (the one it plays)
    summary: pd.DataFrame | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Sensitivity:
    """Forward differences at ``values``: ``jacobian`` of the fitted rows' residuals per unit of
    each parameter's range, ``changes`` of every row's metrics per step, ``step`` per parameter
    in its own unit; singular values, numerical rank and the 1-sigma uncertainty per parameter
    (Gauss-Newton: s^2 (J^T J)^-1, s^2 the residuals' mean square; inf where not identified)."""

    values: dict[str, float]
    jacobian: np.ndarray
    changes: dict[str, dict[str, dict[str, float]]]  # parameter -> row key -> metric -> change
    step: dict[str, float]
    singular_values: np.ndarray
    rank: int
    sigma: dict[str, float]


@dataclass
class FitResult:
    """Every evaluation in order, the best one, and the sensitivities at the start and the fit."""

    evaluations: list[Evaluation] = field(default_factory=list)
    best: Evaluation | None = None
    at_default: Evaluation | None = None
    at_best: Evaluation | None = None  # every row (held out too) at the fitted values
    sensitivity_default: Sensitivity | None = None
    sensitivity_best: Sensitivity | None = None
    study_default: pd.DataFrame | None = None  # every run of the study as written
    study_fitted: pd.DataFrame | None = None  # and at the fitted values


def residuals(
    loaded: LoadedFit, metrics: Mapping[str, dict[str, float] | None], rows: list[TargetRow]
) -> np.ndarray:
    """The weighted, normalised residuals of ``rows`` (metric by metric, row by row); NaN where
    a run failed."""
    out = []
    for row in rows:
        ours = metrics.get(row.key)
        for name, metric in loaded.fit.targets.metrics.items():
            target = row.values[name]
            scale = abs(target) if metric.normalise == "relative" else float(metric.normalise)
            value = math.nan if ours is None else ours[name]
            out.append(math.sqrt(metric.weight) * (value - target) / scale)
    return np.array(out)


def fitted_rows(loaded: LoadedFit) -> list[TargetRow]:
    """The rows the objective sums over (those not held out)."""
    return [row for row in loaded.rows if not row.held_out]


class Evaluator:
    """Runs candidates through the study executor, a batch at a time, into ``out_dir``."""

    def __init__(
        self,
        loaded: LoadedFit,
        out_dir: Path,
        jobs: int,
        executor: Executor = "local",
        scheduler: str | None = None,
        on_run: Callable[[dict], None] | None = None,
    ) -> None:
        self.loaded = loaded
        self.batch = BatchRunner(out_dir / "evaluations", jobs, executor, scheduler, on_run)

    def __call__(
        self, candidates: list[dict[str, float]], every_row: bool = False
    ) -> list[Evaluation]:
        """The candidates' evaluations (every row's runs with ``every_row``, else the fitted
        rows' only)."""
        loaded = self.loaded
        rows = loaded.rows if every_row else fitted_rows(loaded)
        chosen = [loaded.rows.index(row) for row in rows]
        parts = self.batch([loaded.specs(values, chosen) for values in candidates])
        names = list(loaded.fit.targets.metrics)
        out = []
        for values, part in zip(candidates, parts, strict=True):
            metrics: dict[str, dict[str, float] | None] = {}
            reasons = []
            for row, (_, run) in zip(rows, part.iterrows(), strict=True):
                got = {n: float(run[n]) for n in names}
                if run["status"] != "ok" or not all(math.isfinite(v) for v in got.values()):
                    metrics[row.key] = None
                    reasons.append(f"{row.key}: {run['reason'] or 'a metric is not finite'}")
                else:
                    metrics[row.key] = got
            r = residuals(loaded, metrics, fitted_rows(loaded))
            objective = float(r @ r) if np.isfinite(r).all() else FAILED_OBJECTIVE
            played = part.assign(tuning=[row.tuning for row in rows])
            out.append(Evaluation(dict(values), metrics, objective, "; ".join(reasons), played))
        return out

    def study(self, values: Mapping[str, float]) -> pd.DataFrame:
        """The summary of every run of the study (all its controllers) at ``values``."""
        (summary,) = self.batch([self.loaded.study_specs(values)])
        return summary


def cma_fit(
    loaded: LoadedFit,
    evaluate: Evaluator,
    on_generation: Callable[[list[Evaluation]], None] | None = None,
) -> list[Evaluation]:
    """CMA-ES in the unit box of the free parameters from the fit's start, seeded, within
    its evaluation budget; every evaluation in order."""
    import cma

    spec = loaded.fit.optimiser
    free = loaded.fit.parameters
    start = loaded.start()
    x0 = [free[n].to_unit(start[n]) for n in loaded.names]
    options: dict[str, object] = {
        "bounds": [0.0, 1.0],
        "seed": spec.seed,
        "maxfevals": spec.evaluations,
        "verbose": -9,
    }
    if spec.population is not None:
        options["popsize"] = spec.population
    es = cma.CMAEvolutionStrategy(x0, spec.sigma0, options)
    done: list[Evaluation] = []
    while not es.stop() and len(done) < spec.evaluations:
        asked = es.ask()
        batch = asked[: spec.evaluations - len(done)]
        candidates = [
            {n: free[n].from_unit(float(x[i])) for i, n in enumerate(loaded.names)} for x in batch
        ]
        evaluations = evaluate(candidates)
        done += evaluations
        if on_generation:
            on_generation(evaluations)
        if len(batch) < len(asked):
            break  # the budget ends inside this generation: CMA-ES needs whole generations
        es.tell(asked, [e.objective for e in evaluations])
    return done


def sensitivity(loaded: LoadedFit, evaluate: Evaluator, at: Evaluation) -> Sensitivity:
    """Forward differences of every row's metrics at ``at`` (its runs must cover every row),
    one step of :data:`SENSITIVITY_STEP` of each range (backwards at the upper bound)."""
    free = loaded.fit.parameters
    signs, candidates = [], []
    for name in loaded.names:
        unit = free[name].to_unit(at.values[name])
        sign = 1.0 if unit + SENSITIVITY_STEP <= 1.0 else -1.0
        moved = dict(at.values, **{name: free[name].from_unit(unit + sign * SENSITIVITY_STEP)})
        signs.append(sign)
        candidates.append(moved)
    moved_evaluations = evaluate(candidates, every_row=True)
    rows = fitted_rows(loaded)
    base = residuals(loaded, at.metrics, rows)
    columns, changes, step = [], {}, {}
    for name, sign, shifted in zip(loaded.names, signs, moved_evaluations, strict=True):
        columns.append(
            (residuals(loaded, shifted.metrics, rows) - base) / (sign * SENSITIVITY_STEP)
        )
        step[name] = shifted.values[name] - at.values[name]
        changes[name] = {
            row.key: {
                m: (shifted.metrics[row.key] or {}).get(m, math.nan)
                - (at.metrics[row.key] or {}).get(m, math.nan)
                for m in loaded.fit.targets.metrics
            }
            for row in loaded.rows
        }
    J = np.column_stack(columns)
    singular = np.linalg.svd(J, compute_uv=False) if np.isfinite(J).all() else np.array([])
    rank = int((singular > RANK_TOLERANCE * singular.max()).sum()) if singular.size else 0
    return Sensitivity(
        dict(at.values),
        J,
        changes,
        step,
        singular,
        rank,
        _uncertainty(loaded, J, base, at.values, rank),
    )


def _uncertainty(
    loaded: LoadedFit, J: np.ndarray, r: np.ndarray, values: dict[str, float], rank: int
) -> dict[str, float]:
    """1-sigma per parameter in its own unit from s^2 (J^T J)^-1 (inf: not identified)."""
    m, n = J.shape
    names = loaded.names
    if rank < n or not np.isfinite(r).all():
        return dict.fromkeys(names, math.inf)
    s2 = float(r @ r) / (m - n) if m > n else math.nan
    cov_unit = s2 * np.linalg.inv(J.T @ J)
    out = {}
    for j, name in enumerate(names):
        p = loaded.fit.parameters[name]
        lo, hi = p.bounds
        per_unit = values[name] * math.log(hi / lo) if p.scale == "log" else hi - lo
        out[name] = math.sqrt(max(cov_unit[j, j], 0.0)) * per_unit
    return out


def run_fit(
    loaded: LoadedFit,
    evaluate: Evaluator,
    on_generation: Callable[[list[Evaluation]], None] | None = None,
) -> FitResult:
    """The whole fit: every row at the study's values and their sensitivity, CMA-ES, then every
    row at the best candidate and the sensitivity there, and the whole study at both."""
    result = FitResult()
    (result.at_default,) = evaluate([loaded.default_values()], every_row=True)
    result.sensitivity_default = sensitivity(loaded, evaluate, result.at_default)
    result.evaluations = cma_fit(loaded, evaluate, on_generation)
    result.best = min(result.evaluations, key=lambda e: e.objective)
    (result.at_best,) = evaluate([result.best.values], every_row=True)
    result.sensitivity_best = sensitivity(loaded, evaluate, result.at_best)
    result.study_default = evaluate.study(loaded.default_values())
    result.study_fitted = evaluate.study(result.best.values)
    return result


def planned_runs(loaded: LoadedFit) -> int:
    """The most runs a fit makes: every row at the study's values and at the fit with a
    sensitivity step per parameter each, the whole study at both, and the fitted rows per
    evaluation of the budget."""
    n = len(loaded.names)
    rows = 2 * (1 + n) * len(loaded.rows) + 2 * len(loaded.study.runs)
    return rows + loaded.fit.optimiser.evaluations * len(fitted_rows(loaded))


def evaluations_frame(loaded: LoadedFit, evaluations: list[Evaluation]) -> pd.DataFrame:
    """One row per evaluation: its values, objective, reason and each fitted row's metrics."""
    records = []
    for i, e in enumerate(evaluations):
        record: dict[str, object] = {
            "evaluation": i,
            **e.values,
            "objective": e.objective,
            "reason": e.reason,
        }
        for key, metrics in e.metrics.items():
            for m in loaded.fit.targets.metrics:
                record[f"{key} / {m}"] = math.nan if metrics is None else metrics[m]
        records.append(record)
    return pd.DataFrame(records)


# a candidate's new car: its closed loop compiled, by the first worker that runs it (the
# others load it), measured over the paper fit's 60 candidates: 3.2 s each (190 s in all)
NEW_CAR_S = 3.2


def _batches(loaded: LoadedFit) -> list[tuple[int, list[RunSpec]]]:
    """The batches :func:`run_fit` makes, each as (candidates, one candidate's runs): every
    row at the start and its sensitivity, CMA-ES's generations of the fitted rows, every row
    at the best and its sensitivity, the whole study at both."""
    start = loaded.start()
    every = loaded.specs(start)
    fitted = loaded.specs(start, [loaded.rows.index(row) for row in fitted_rows(loaded)])
    spec, n = loaded.fit.optimiser, len(loaded.names)
    population = spec.population or 4 + int(3 * math.log(n))  # CMA-ES's default
    generations = [min(population, spec.evaluations - k)
                   for k in range(0, spec.evaluations, population)]  # fmt: skip
    study = loaded.study_specs(start)
    return [(1, every), (n, every), *((k, fitted) for k in generations), (1, every), (n, every),
            (1, study), (1, study)]  # fmt: skip


def estimated_fit_s(
    loaded: LoadedFit, jobs: int, measured: Measured | None = None, own: Measured | None = None
) -> float:
    """The wall time of the whole fit on ``jobs`` workers [s]: per batch (:func:`_batches`,
    each a fresh set of workers) its runs at the measured cost of their kind
    (:func:`~workbench.studies.estimate.run_s`) and, where a free parameter changes the car, its
    closed loop or a tuning, every candidate's car and controllers built anew (a new car or
    tuning compiles them: at the builds per run that ``own``, this fit's earlier evaluations,
    measured, else :data:`NEW_CAR_S` and the families' cold builds), shared out over the
    workers."""
    workers = max(1, jobs)
    heads = {p.path.split(".")[0] for p in loaded.fit.parameters.values()}
    new_car = bool(heads & {"params", "simulation"})
    per_run = None if own is None else own.build_per_run_s
    total = CLIENT_START_S
    for candidates, specs in _batches(loaded):
        if not new_car and "tuning" not in heads:
            total += batch_s(specs * candidates, min(workers, candidates * len(specs)), measured)
            continue
        # a new car compiles its closed loop and every controller; a new tuning its controller
        if per_run is not None:
            builds = per_run * len(specs)
        else:
            configs = {config_key(s.controller, s.tuning): s for s in specs}
            builds = NEW_CAR_S * new_car + sum(build_s(s, None) for s in configs.values())
        runs = sum(run_s(s, measured) for s in specs)
        total += candidates * (runs + builds) / workers + WORKER_START_S * (workers > 1)
    return total
