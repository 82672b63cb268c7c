"""A tune's files: ``tuned.csv`` (each family's best point per budget and training scenario),
``frontier.csv``, ``tuned_tunings.yaml`` (tunings a study takes verbatim), ``evaluations.csv``
(every point), ``held_out.csv``, the figures ``front_<scenario>.png`` (energy against max
deviation: the tuned fronts, every evaluated point, the hand-picked tunings hollow, the
baselines and the frontier) and ``convergence.png``, and ``report.md`` (the verdict per
budget with its share of the frontier and each family's C step, the held-out table, the
families that cannot reach a budget and what their runs show)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd
import yaml

from workbench.files import atomic_path
from workbench.search.tune import (
    Point,
    TuneResult,
    best_at,
    evaluations_per_family,
    points_frame,
    tuned_frame,
    tuned_name,
    tuned_tunings,
)
from workbench.search.tune_file import LoadedTune
from workbench.studies.style import family_colour

REPORT_FILE = "report.md"
BASELINE_MARKERS = {"friction_only": "s", "phased_regen": "D"}


class _Plain(yaml.SafeDumper):
    """A YAML dumper without anchors: two budgets that share a tuning each spell it out."""

    def ignore_aliases(self, data: object) -> bool:
        return True


def _csv(frame: pd.DataFrame, path: Path) -> None:
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False)


def verdict_frame(loaded: LoadedTune, result: TuneResult, frontier: pd.DataFrame) -> pd.DataFrame:
    """Per budget and family (baselines too): feasible, total energy, its share of the
    frontier, the worst deviation and the evaluations spent; ``winner`` marks the most energy
    among those that keep the budget."""
    records = []
    for budget in loaded.tune.budgets:
        bound = frontier[frontier.budget_m == budget]["energy_bound_J"].sum(min_count=1)
        entries: list[tuple[str, Point | None, bool, int]] = []
        for family in loaded.tune.families:
            best, feasible = best_at(result.points[family], budget)
            entries.append((family, best, feasible, result.evaluations(family)))
        entries += [(n, p, p.within(budget), 1) for n, p in result.baselines.items()]
        rows: list[dict[str, Any]] = []
        for family, point, feasible, evaluations in entries:
            energy = point.energy_J if point is not None else math.nan
            rows.append({
                "budget_m": budget, "family": family, "feasible": feasible,
                "total_energy_J": energy, "frontier_J": bound,
                "share_of_frontier_pct": 100.0 * energy / bound if bound else math.nan,
                "worst_deviation_m": point.worst_deviation_m if point else math.nan,
                "evaluations": evaluations, "winner": False,
            })  # fmt: skip
        feasible_rows = [r for r in rows if r["feasible"]]
        if feasible_rows:
            max(feasible_rows, key=lambda r: r["total_energy_J"])["winner"] = True
        records += rows
    return pd.DataFrame(records)


def _front_figure(
    loaded: LoadedTune, result: TuneResult, frontier: pd.DataFrame, scenario: str, path: Path
) -> None:
    fig, ax = plt.subplots(figsize=(8.5, 5.0))
    for family, points in result.points.items():
        colour = family_colour(family)
        ok = [p for p in points if p.ok]
        ax.scatter([p.deviation[scenario] for p in ok], [p.energy[scenario] / 1e3 for p in ok],
                   s=8, color=colour, alpha=0.25, linewidths=0)  # fmt: skip
        tuned = [best_at(points, b) for b in loaded.tune.budgets]
        xs = [p.deviation[scenario] for p, _ in tuned if p is not None]
        ys = [p.energy[scenario] / 1e3 for p, _ in tuned if p is not None]
        ax.plot(xs, ys, "-o", color=colour, label=f"{family}: tuned per budget")
        for name, p in result.hand_picked.get(family, {}).items():
            if p.ok:
                ax.scatter(p.deviation[scenario], p.energy[scenario] / 1e3, s=60,
                           facecolors="none", edgecolors=colour, linewidths=1.5)  # fmt: skip
                ax.annotate(name, (p.deviation[scenario], p.energy[scenario] / 1e3),
                            fontsize=6, color=colour, xytext=(3, 3),
                            textcoords="offset points")  # fmt: skip
    for name, p in result.baselines.items():
        if p.ok:
            ax.scatter(p.deviation[scenario], p.energy[scenario] / 1e3, color="black",
                       marker=BASELINE_MARKERS.get(name, "x"), label=name)  # fmt: skip
    edge = frontier[frontier.scenario == scenario].sort_values("budget_m")
    ax.plot(edge.budget_m, edge.energy_bound_J / 1e3, "k--", label="clairvoyant frontier")
    ax.scatter([], [], s=60, facecolors="none", edgecolors="grey", label="hand-picked tunings")
    ax.set_xscale("log")
    ax.set_xlabel("max deviation from the nominal path [m] (log)")
    ax.set_ylabel("recuperated energy [kJ]")
    ax.set_title(f"{scenario}: each family's tuned front (faint: every evaluated tuning)")
    for budget in loaded.tune.budgets:
        ax.axvline(budget, color="grey", lw=0.5, ls=":")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def _convergence_figure(loaded: LoadedTune, result: TuneResult, path: Path) -> None:
    budgets = loaded.tune.budgets
    fig, axes = plt.subplots(1, len(budgets), figsize=(4.0 * len(budgets), 3.4), squeeze=False)
    for ax, budget in zip(axes[0], budgets, strict=True):
        for family, points in result.points.items():
            best, curve = math.nan, []
            for p in points:
                if p.within(budget) and not p.energy_J <= best:
                    best = p.energy_J
                curve.append(best / 1e3)
            ax.plot(range(len(curve)), curve, color=family_colour(family),
                    label=family)  # fmt: skip
        ax.set_title(f"budget {budget:g} m")
        ax.set_xlabel("evaluation")
        ax.set_ylabel("best energy within budget [kJ]")
    axes[0][-1].legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def _kj(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{value / 1e3:.1f}"


def _diagnosis(loaded: LoadedTune, result: TuneResult, runs_dir: Path) -> list[str]:
    """For each family and budget it cannot reach: its least-deviation point and what its
    worst run shows (the runs' own summary rows)."""
    lines = []
    for family in loaded.tune.families:
        for budget in loaded.tune.budgets:
            best, feasible = best_at(result.points[family], budget)
            if feasible or best is None:
                continue
            worst = max(best.deviation, key=lambda s: best.deviation[s])
            row = json.loads((runs_dir / f"{best.run_ids[worst]}.json").read_text())
            lines.append(
                f"- **{family}** cannot keep {budget:g} m: its least-deviation tuning reaches "
                f"{best.worst_deviation_m:.2f} m, worst in {worst} (front tyres saturated "
                f"{row['front_saturated_s']:.2f} s, largest tyre utilisation "
                f"{row['max_tyre_utilisation']:.2f}, yaw-rate RMS error "
                f"{row['yaw_rate_rms_error']:.4f} rad/s, side slip up to "
                f"{row['max_sideslip_deg']:.2f} deg); its knobs there: "
                + ", ".join(f"{k} = {v:.4g}" for k, v in best.values.items())
            )
    return lines


def _held_out_lines(loaded: LoadedTune, result: TuneResult, held: pd.DataFrame) -> list[str]:
    if held.empty:
        return ["No held-out studies were named."]
    lines = [
        "| family | budget m | trained: mean energy per scenario kJ | trained: worst dev. m "
        "| held-out study | runs | mean energy kJ | worst dev. m | runs within budget |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for family in loaded.tune.families:
        for budget in loaded.tune.budgets:
            best, _ = best_at(result.points[family], budget)
            if best is None:
                continue
            trained = best.energy_J / len(best.energy)
            for study, part in held.groupby("study", sort=False):
                rows = part[(part.controller == family) & (part.tuning == tuned_name(budget))]
                if rows.empty:
                    continue
                ok = rows[rows.status == "ok"]
                kept = int(rows.keeps_budget.fillna(False).astype(bool).sum())
                lines.append(
                    f"| {family} | {budget:g} | {_kj(trained)} | {best.worst_deviation_m:.2f} "
                    f"| {study} | {len(rows)} | {_kj(ok.recuperated_energy_J.mean())} "
                    f"| {ok.max_deviation_m.max():.2f} | {kept} / {len(rows)} |"
                )
    return lines


def write_tune(
    loaded: LoadedTune,
    result: TuneResult,
    frontier: pd.DataFrame,
    held: pd.DataFrame,
    out_dir: Path,
    c_times: dict[str, dict] | None = None,
    wall_s: float | None = None,
) -> Path:
    """Write every file of the tune into ``out_dir``; the report's path."""
    _write_tables(loaded, result, frontier, held, out_dir)
    for scenario in loaded.scenarios:
        _front_figure(loaded, result, frontier, scenario, out_dir / f"front_{scenario}.png")
    _convergence_figure(loaded, result, out_dir / "convergence.png")
    lines = _effort_lines(loaded, wall_s)
    lines += _verdict_lines(verdict_frame(loaded, result, frontier), c_times)
    lines += ["", "## Fronts", ""]
    lines += [f"![{s}](front_{s}.png)" for s in loaded.scenarios]
    lines += ["", "## Convergence", "", "![convergence](convergence.png)", ""]
    lines += ["## Held out", "", "The tuned tunings, untouched, on studies they were not "
              "tuned on (the run keeps the budget it was tuned for, or not).", ""]  # fmt: skip
    lines += _held_out_lines(loaded, result, held)
    lines += ["", "## Budgets a family cannot reach", ""]
    runs_dir = out_dir / "evaluations" / "runs"
    lines += _diagnosis(loaded, result, runs_dir) or ["Every family reaches every budget."]
    report = out_dir / REPORT_FILE
    with atomic_path(report) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return report


def _write_tables(loaded: LoadedTune, result: TuneResult, frontier: pd.DataFrame,
                  held: pd.DataFrame, out_dir: Path) -> None:  # fmt: skip
    """The tune's tables: the tuned tunings beside the frontier's bound, the frontier, every
    evaluation, the held-out runs, and the tuned tunings as a study file's tunings."""
    tuned = tuned_frame(loaded, result)
    bound = frontier.set_index(["scenario", "budget_m"])["energy_bound_J"]
    keys = zip(tuned.scenario, tuned.budget_m, strict=True)
    tuned["energy_bound_J"] = [bound.get(key, math.nan) for key in keys]
    _csv(tuned, out_dir / "tuned.csv")
    _csv(frontier, out_dir / "frontier.csv")
    _csv(points_frame(loaded, result), out_dir / "evaluations.csv")
    _csv(held, out_dir / "held_out.csv")
    with atomic_path(out_dir / "tuned_tunings.yaml") as tmp:
        tmp.write_text(yaml.dump(tuned_tunings(loaded, result), Dumper=_Plain, sort_keys=False))


def _effort_lines(loaded: LoadedTune, wall_s: float | None) -> list[str]:
    """The report's head: the training scenarios and budgets, the effort each family got and
    the knobs it searched, the tune's wall time."""
    search = loaded.tune.search
    n = evaluations_per_family(loaded)
    lines = [
        f"# Tune {loaded.tune.name}",
        "",
        loaded.tune.description,
        "",
        f"Training scenarios: {', '.join(loaded.scenarios)}. Budgets (max deviation in every "
        f"training scenario): {', '.join(f'{b:g} m' for b in loaded.tune.budgets)}.",
        "",
        f"**Equal effort**: every family got {n} evaluations (its start tuning and "
        f"{len(loaded.tune.budgets)} budgets x {search.generations} generations x "
        f"{search.population} CMA-ES candidates, seed {search.seed}), each a closed-loop run "
        f"on every one of the {len(loaded.scenarios)} training scenarios "
        f"({n * len(loaded.scenarios)} runs per family; a candidate met twice is run once).",
        "",
        "| family | knobs searched (bounds, scale) |",
        "| --- | --- |",
    ]
    for family, knobs in loaded.knobs.items():
        described = "; ".join(f"{p} [{k.bounds[0]:g}, {k.bounds[1]:g}] {k.scale}"
                              for p, k in knobs.items())  # fmt: skip
        lines.append(f"| {family} | {described} |")
    if wall_s is not None:
        lines += ["", f"Wall time of this tune: {wall_s:.0f} s."]
    return lines


def _verdict_lines(verdicts: pd.DataFrame, c_times: dict[str, dict] | None) -> list[str]:
    """The verdict per budget: each family's best tuning that keeps it, its energy and share
    of the frontier, beside the bench's C step time."""
    lines = [
        "",
        "## Verdict per budget",
        "",
        "The most recuperated energy (summed over the training scenarios) among the tunings "
        "that keep the budget in every training scenario; its share of the clairvoyant "
        "frontier (the most any controller could recover at that budget, summed alike); the "
        "C step time from the bench (median / max µs, `workbench bench`).",
        "",
        "| budget m | family | keeps it | energy kJ | share of frontier % | worst dev. m "
        "| evaluations | C step µs |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for _, v in verdicts.iterrows():
        c = (c_times or {}).get(v.family)
        step = f"{c['median']:.1f} / {c['max']:.1f}" if c else "-"
        name = f"**{v.family}**" if v.winner else v.family
        lines.append(
            f"| {v.budget_m:g} | {name} | {'yes' if v.feasible else 'no'} "
            f"| {_kj(v.total_energy_J)} | {v.share_of_frontier_pct:.1f} "
            f"| {v.worst_deviation_m:.2f} | {v.evaluations} | {step} |"
        )
    if not c_times:
        lines += ["", "(No bench file: run `workbench bench` and pass `--bench` for C times.)"]
    return lines
