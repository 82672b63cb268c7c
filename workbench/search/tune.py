"""``workbench tune``: each family's best recuperated energy at each deviation budget of a
ladder, at equal search effort, beside the clairvoyant frontier.

The question per family and budget b is a constrained one: the most recuperated energy summed
over the training scenarios with the largest path deviation <= b in every one of them. It is
answered by one CMA-ES per family and budget (the ``cma`` package, as ``workbench fit``) on an
exact penalty that a candidate beyond the budget cannot win with:

    f = -E / 1 MJ                   if max deviation <= b in every scenario (f in (-1, 0]),
    f = 1000 + (max deviation - b)  otherwise (always worse; graded, so the search is led back),

and a failed run scores :data:`FAILED`. CMA-ES ranks candidates, so the step in f between the
two branches costs it nothing. One constrained search per budget rather than one
multi-objective search per family: at the few dozen evaluations a budget gets here, CMA-ES's
adapted step finds a budget's best much closer than a non-dominated-sorting GA's population
spreads over a whole front; and all of a family's evaluations are pooled, so each budget's
answer is the best feasible point the family's searches met at any budget. The budgets run
tightest first; each later search starts from the family's best point so far at its budget.
Every family gets the same number of evaluations: its start tuning plus budgets x generations
x population candidates, each a run on every training scenario.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from controllers.registry import CONTROLLERS
from workbench.search.candidates import BatchRunner
from workbench.search.tune_file import START, LoadedTune

FAILED = 1e6  # a candidate with a failed run: above every other objective
INFEASIBLE = 1000.0  # added to the violation of a candidate beyond the budget
ENERGY_SCALE = 1e6  # J: the feasible objective -E / ENERGY_SCALE lies in (-1, 0]


@dataclass(frozen=True)
class Point:
    """One evaluated tuning of a family: its free knobs' values, its full tuning, and its
    metrics on every training scenario (empty where a run failed, with the reason)."""

    family: str
    values: dict[str, float]
    tuning: dict[str, Any]
    energy: dict[str, float]  # scenario -> recuperated energy [J]
    deviation: dict[str, float]  # scenario -> max deviation [m]
    run_ids: dict[str, str]  # scenario -> run id
    reason: str = ""
    budget_m: float = math.nan  # the budget whose search asked for it (nan: the start)
    generation: int = -1

    @property
    def ok(self) -> bool:
        """Whether every training run ended with finite metrics."""
        return not self.reason

    @property
    def energy_J(self) -> float:
        """The recuperated energy summed over the training scenarios [J] (nan if failed)."""
        return sum(self.energy.values()) if self.ok else math.nan

    @property
    def worst_deviation_m(self) -> float:
        """The largest max deviation over the training scenarios [m] (nan if failed)."""
        return max(self.deviation.values()) if self.ok else math.nan

    def within(self, budget: float) -> bool:
        """Whether the point keeps ``budget`` in every training scenario."""
        return self.ok and self.worst_deviation_m <= budget


def objective(point: Point, budget: float) -> float:
    """The exact-penalty objective of ``point`` at ``budget`` (module docstring)."""
    if not point.ok:
        return FAILED
    if point.within(budget):
        return -point.energy_J / ENERGY_SCALE
    return INFEASIBLE + point.worst_deviation_m - budget


def best_at(points: list[Point], budget: float) -> tuple[Point | None, bool]:
    """The point of most energy within ``budget`` (True), or, if none keeps it, the one of
    least worst deviation (False); the earliest among equals; None if every point failed."""
    feasible = [p for p in points if p.within(budget)]
    if feasible:
        return max(feasible, key=lambda p: p.energy_J), True
    ok = [p for p in points if p.ok]
    return (min(ok, key=lambda p: p.worst_deviation_m), False) if ok else (None, False)


def _point(
    family: str, values: dict[str, float], tuning: dict[str, Any], rows: pd.DataFrame, **where
) -> Point:
    energy, deviation, run_ids, reasons = {}, {}, {}, []
    for _, row in rows.iterrows():
        run_ids[row.scenario] = row.run_id
        e, d = float(row.recuperated_energy_J), float(row.max_deviation_m)
        if row.status != "ok" or not (math.isfinite(e) and math.isfinite(d)):
            reasons.append(f"{row.scenario}: {row.reason or 'a metric is not finite'}")
            continue
        energy[row.scenario], deviation[row.scenario] = e, d
    return Point(family, dict(values), tuning, energy, deviation, run_ids, "; ".join(reasons),
                 **where)  # fmt: skip


@dataclass
class TuneResult:
    """Every family's points in order (its start first), the baselines' and the hand-picked
    tunings' points, and the training runs' summary (for the frontier's speed profiles)."""

    points: dict[str, list[Point]] = field(default_factory=dict)
    baselines: dict[str, Point] = field(default_factory=dict)
    hand_picked: dict[str, dict[str, Point]] = field(default_factory=dict)
    training: pd.DataFrame | None = None

    def evaluations(self, family: str) -> int:
        """The candidates evaluated for ``family`` (each a run on every training scenario)."""
        return len(self.points[family])


def evaluations_per_family(loaded: LoadedTune) -> int:
    """What every family gets: its start plus budgets x (generations x population +
    bisections)."""
    s = loaded.tune.search
    return 1 + len(loaded.tune.budgets) * (s.generations * s.population + s.bisections)


def _training(loaded: LoadedTune, batch: BatchRunner, result: TuneResult) -> None:
    """Run the training study as written: baselines, each family's start, the hand-picked."""
    (summary,) = batch([loaded.training.runs])
    result.training = summary
    for name in dict.fromkeys(r.controller for r in loaded.training.runs):
        rows = summary[summary.controller == name]
        if name not in loaded.tune.families:
            result.baselines[name] = _point(name, {}, {}, rows)
            continue
        for tuning, part in rows.groupby("tuning", sort=False):
            run = loaded.runs(name, str(tuning))[0]
            if tuning == START:
                values = loaded.start(name)
                result.points[name] = [_point(name, values, run.tuning, part)]
            else:
                result.hand_picked.setdefault(name, {})[str(tuning)] = _point(
                    name, {}, run.tuning, part
                )


def _values(loaded: LoadedTune, family: str, unit: list[float]) -> dict[str, float]:
    """The knobs' values at ``unit`` of the search's box."""
    knobs = loaded.knobs[family]
    return {path: knob.from_unit(unit[i]) for i, (path, knob) in enumerate(knobs.items())}


def _unit(loaded: LoadedTune, family: str, point: Point) -> np.ndarray:
    return np.array([k.to_unit(point.values[p]) for p, k in loaded.knobs[family].items()])


def _bisection(
    loaded: LoadedTune, family: str, points: list[Point], budget: float, mean: list[float]
) -> list[float]:
    """The next point of the search along the budget's boundary: midway (in the search's box)
    between the best point within the budget and the nearest point beyond it that recovers
    more; without such a pair, midway between the best point (or the least-deviation one) and
    the search's mean. The best of a constrained search lies on its constraint (a tighter
    budget costs energy), which CMA-ES's samples straddle: halving the gap closes on it."""
    best, feasible = best_at(points, budget)
    if best is None:
        return mean
    here = _unit(loaded, family, best)
    richer = [p for p in points if p.ok and not p.within(budget) and p.energy_J > best.energy_J]
    if feasible and richer:
        there = min((_unit(loaded, family, p) for p in richer),
                    key=lambda u: float(np.sum((u - here) ** 2)))  # fmt: skip
    else:
        there = np.array(mean)
    return [float(v) for v in 0.5 * (here + there)]


def _evaluate(
    loaded: LoadedTune,
    batch: BatchRunner,
    requests: list[tuple[str, dict[str, float], str]],
    budget: float,
    generation: int,
) -> dict[str, list[Point]]:
    """Run (family, values, label) candidates as one batch; each family's points in order."""
    candidates = [(f, v, loaded.specs(f, v, label)) for f, v, label in requests]
    parts = batch([specs for _, _, specs in candidates])
    fresh: dict[str, list[Point]] = {f: [] for f, _, _ in requests}
    for (family, values, specs), rows in zip(candidates, parts, strict=True):
        fresh[family].append(_point(family, values, specs[0].tuning, rows, budget_m=budget,
                                    generation=generation))  # fmt: skip
    return fresh


def run_tune(
    loaded: LoadedTune,
    batch: BatchRunner,
    on_generation: Callable[[str, float, int], None] | None = None,
) -> TuneResult:
    """The whole search (module docstring); every point in order, per family."""
    import cma

    result = TuneResult()
    _training(loaded, batch, result)
    search = loaded.tune.search
    families = list(loaded.tune.families)
    for b, budget in enumerate(loaded.tune.budgets):
        strategies = {}
        for f, family in enumerate(families):
            knobs = loaded.knobs[family]
            best, _ = best_at(result.points[family], budget)
            start = best.values if best is not None else loaded.start(family)
            options = {"bounds": [0.0, 1.0], "popsize": search.population, "verbose": -9,
                       "seed": search.seed * 1000 + 100 * f + b + 1}  # fmt: skip
            x0 = [knob.to_unit(start[path]) for path, knob in knobs.items()]
            if len(x0) == 1:  # cma 4.6 fails to cap one coordinate's step (set_i of size 1)
                options["maxstd"] = math.inf
            strategies[family] = cma.CMAEvolutionStrategy(x0, search.sigma0, options)
        for generation in range(search.generations):
            asked = {family: strategies[family].ask() for family in families}
            requests = [
                (
                    family,
                    _values(loaded, family, [float(v) for v in x]),
                    f"b{budget:g}_g{generation}_{k}",
                )
                for family in families
                for k, x in enumerate(asked[family])
            ]
            fresh = _evaluate(loaded, batch, requests, budget, generation)
            for family in families:
                result.points[family] += fresh[family]
                strategies[family].tell(
                    asked[family], [objective(p, budget) for p in fresh[family]]
                )
            if on_generation:
                on_generation("search", budget, generation)
        for step in range(search.bisections):
            requests = []
            for family in families:
                mean = [float(v) for v in strategies[family].mean]
                unit = _bisection(loaded, family, result.points[family], budget, mean)
                requests.append((family, _values(loaded, family, unit), f"b{budget:g}_s{step}"))
            fresh = _evaluate(loaded, batch, requests, budget, search.generations + step)
            for family in families:
                result.points[family] += fresh[family]
    return result


def tuned_name(budget: float) -> str:
    """The name of a family's tuning for ``budget`` in ``tuned_tunings.yaml``."""
    return f"within_{budget:g}m"


def tuned_values(family: str, tuning: dict[str, Any]) -> dict[str, Any]:
    """The fields of ``tuning`` that differ from the family's defaults: what a study's
    ``controllers[].tunings`` entry takes to rebuild it exactly."""
    default = CONTROLLERS[family].tuning().model_dump(mode="json")
    return {k: v for k, v in tuning.items() if v != default[k]}


def tuned_tunings(loaded: LoadedTune, result: TuneResult) -> dict[str, dict[str, dict]]:
    """family -> {tuned name -> tuning values} for every budget the family has a point at
    (its best within the budget, or its least-deviation point where none keeps it)."""
    out: dict[str, dict[str, dict]] = {}
    for family in loaded.tune.families:
        out[family] = {}
        for budget in loaded.tune.budgets:
            best, _ = best_at(result.points[family], budget)
            if best is not None:
                out[family][tuned_name(budget)] = tuned_values(family, best.tuning)
    return out


def _scenario_metrics(point: Point | None, scenario: str) -> dict[str, object]:
    """A point's energy and deviation in ``scenario``, its totals and run id (NaN, '' where it
    failed or there is none)."""
    if point is None or not point.ok:
        run_id = point.run_ids.get(scenario, "") if point is not None else ""
        return dict.fromkeys(TUNED_METRICS, math.nan) | {"run_id": run_id}
    return {
        "recuperated_energy_J": point.energy[scenario],
        "max_deviation_m": point.deviation[scenario],
        "total_energy_J": point.energy_J,
        "worst_deviation_m": point.worst_deviation_m,
        "run_id": point.run_ids[scenario],
    }


TUNED_METRICS = ("recuperated_energy_J", "max_deviation_m", "total_energy_J", "worst_deviation_m")


def tuned_frame(loaded: LoadedTune, result: TuneResult) -> pd.DataFrame:
    """``tuned.csv``: one row per family x budget x training scenario (baselines too, as
    points), with the family's evaluations and whether the point keeps the budget."""
    records = []
    seed = loaded.tune.search.seed
    for budget in loaded.tune.budgets:
        chosen: list[tuple[str, str, Point | None, bool, int]] = []
        for family in loaded.tune.families:
            best, feasible = best_at(result.points[family], budget)
            chosen.append((family, tuned_name(budget), best, feasible,
                           result.evaluations(family)))  # fmt: skip
        for name, baseline in result.baselines.items():
            chosen.append((name, "default", baseline, baseline.within(budget), 1))
        for family, tuning, point, feasible, evaluations in chosen:
            for scenario in loaded.scenarios:
                records.append({
                    "family": family, "budget_m": budget, "tuning": tuning,
                    "scenario": scenario, **_scenario_metrics(point, scenario),
                    "feasible": feasible, "evaluations": evaluations, "seed": seed,
                })  # fmt: skip
    return pd.DataFrame(records)


def points_frame(loaded: LoadedTune, result: TuneResult) -> pd.DataFrame:
    """``evaluations.csv``: every evaluated point of every family in order, its knobs'
    values, the budget and generation that asked for it, its totals and each scenario's."""
    records = []
    for family, points in result.points.items():
        for i, p in enumerate(points):
            record: dict[str, object] = {
                "family": family,
                "evaluation": i,
                "budget_m": p.budget_m,
                "generation": p.generation,
            }
            record |= {f"{family}.{k}": v for k, v in p.values.items()}
            record |= {"total_energy_J": p.energy_J, "worst_deviation_m": p.worst_deviation_m,
                       "reason": p.reason}  # fmt: skip
            for scenario in loaded.scenarios:
                record[f"{scenario} / energy_J"] = p.energy.get(scenario, math.nan)
                record[f"{scenario} / max_deviation_m"] = p.deviation.get(scenario, math.nan)
            records.append(record)
    return pd.DataFrame(records)


def planned_runs(loaded: LoadedTune) -> int:
    """The most closed-loop runs the search makes (the training study's and every family's
    candidates on every training scenario; runs met before are not run again)."""
    n = len(loaded.scenarios)
    candidates = (evaluations_per_family(loaded) - 1) * len(loaded.tune.families)
    return len(loaded.training.runs) + candidates * n


def estimated_search_s(loaded: LoadedTune, jobs: int, run_s: Callable[[list], float]) -> float:
    """A rough wall time of the search on ``jobs`` workers: each family's start runs times its
    candidates, plus building (compiling) a controller for each new tuning."""
    total = run_s(loaded.training.runs)
    per = evaluations_per_family(loaded) - 1
    for family in loaded.tune.families:
        runs = loaded.runs(family, START)
        spec = CONTROLLERS[family]
        build = spec.build_s(spec.tuning.model_validate(runs[0].tuning))
        total += per * (run_s(runs) + build * min(jobs, len(runs)))
    return total / max(1, jobs)
