"""A fit's files: ``evaluations.csv`` (every candidate), ``fitted.yaml`` (the fitted value of
every free parameter by its path), ``fitted_params.yaml`` (a parameter file a study can name:
the study's own car with the fitted ``params.`` values), ``convergence.png`` and ``fit.md``
(parameters with their uncertainty, identifiability, targets against default and fitted
values with held-out rows marked, the local sensitivities)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd
import yaml

from models.config_file import set_path
from workbench.files import atomic_path
from workbench.search.fit_file import LoadedFit
from workbench.search.fitting import (
    FAILED_OBJECTIVE,
    RANK_TOLERANCE,
    SENSITIVITY_STEP,
    Evaluation,
    FitResult,
    Sensitivity,
    evaluations_frame,
    fitted_rows,
    residuals,
)
from workbench.studies.glance import verdict
from workbench.studies.paper import paper_trends, q2_behaviour
from workbench.studies.style import legend_outside

REPORT_FILE = "fit.md"


def fitted_params(loaded: LoadedFit, values: dict[str, float]) -> dict:
    """The study's parameter override with the fitted ``params.`` values set."""
    data = dict(loaded.params_override)
    for name, p in loaded.fit.parameters.items():
        head, *rest = p.path.split(".")
        if head == "params":
            data = set_path(data, rest, values[name])
    return data


def _number(value: float) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-" if value is None or math.isnan(value) else "not identified"
    return f"{value:.4g}"


def _parameter_lines(loaded: LoadedFit, result: FitResult) -> list[str]:
    assert result.best is not None and result.sensitivity_best is not None
    defaults = loaded.default_values()
    lines = [
        "## Parameters",
        "",
        "| parameter | path | bounds | scale | study | fitted | 1-sigma | range from |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, p in loaded.fit.parameters.items():
        lo, hi = p.bounds
        lines.append(
            f"| {name} | `{p.path}` | {lo:g} - {hi:g} | {p.scale} | {_number(defaults[name])} | "
            f"{_number(result.best.values[name])} | "
            f"{_number(result.sensitivity_best.sigma[name])} | {p.why or '-'} |"
        )
    lines += [
        "",
        "1-sigma: Gauss-Newton, s^2 (J^T J)^-1 with J the residuals' forward "
        f"differences at the fit (steps of {SENSITIVITY_STEP:.0%} of each range) and s^2 "
        "their mean square over the degrees of freedom; a local figure, not a profile.",
        "",
    ]
    return lines


def _identifiability_lines(loaded: LoadedFit, result: FitResult) -> list[str]:
    n = len(loaded.names)
    m = len(fitted_rows(loaded)) * len(loaded.fit.targets.metrics)
    lines = [
        "## Identifiability",
        "",
        f"{m} residuals (fitted rows x metrics) for {n} parameters. Numerical rank: singular "
        f"values of J above {RANK_TOLERANCE:g} of the largest.",
        "",
        "| at | singular values | rank | condition |",
        "|---|---|---|---|",
    ]
    for label, s in (
        ("study's values", result.sensitivity_default),
        ("fit", result.sensitivity_best),
    ):
        if s is None or not s.singular_values.size:
            lines.append(f"| {label} | - | - | - |")
            continue
        values = ", ".join(f"{v:.3g}" for v in s.singular_values)
        condition = s.singular_values.max() / s.singular_values.min()
        lines.append(f"| {label} | {values} | {s.rank} of {n} | {condition:.3g} |")
    return [*lines, ""]


def _target_lines(loaded: LoadedFit, result: FitResult) -> list[str]:
    assert result.at_default is not None and result.at_best is not None
    metrics = list(loaded.fit.targets.metrics)
    title = "the paper" if loaded.fit.targets.source == "paper_values" else "the targets"
    lines = [
        f"## Beside {title}",
        "",
        "Targets against the study's values (default) and the fitted ones; residual: "
        "sqrt(weight) (ours - target) / normaliser. Held-out rows are not in the objective: "
        "their fitted column is a prediction.",
        "",
        "| row | metric | target | default | fitted | residual default | residual fitted | |",
        "|---|---|---|---|---|---|---|---|",
    ]
    r_default = residuals(loaded, result.at_default.metrics, loaded.rows)
    r_best = residuals(loaded, result.at_best.metrics, loaded.rows)
    k = 0
    for row in loaded.rows:
        for m in metrics:
            ours = [
                (e.metrics[row.key] or {}).get(m, math.nan)
                for e in (result.at_default, result.at_best)
            ]
            mark = "held out" if row.held_out else "fitted"
            lines.append(
                f"| {row.key} | {m} | {_number(row.values[m])} | {_number(ours[0])} | "
                f"{_number(ours[1])} | {r_default[k]:+.3f} | {r_best[k]:+.3f} | {mark} |"
            )
            k += 1
    lines.append("")
    for label, held in (("fitted rows", False), ("held-out rows", True)):
        idx = [
            i * len(metrics) + j
            for i, row in enumerate(loaded.rows)
            if row.held_out == held
            for j in range(len(metrics))
        ]
        if not idx:
            continue
        rms = [math.sqrt(sum(r[i] ** 2 for i in idx) / len(idx)) for r in (r_default, r_best)]
        lines.append(f"- RMS residual over the {label}: default {rms[0]:.3f}, fitted {rms[1]:.3f}")
    return [*lines, ""]


def _trend_lines(loaded: LoadedFit, result: FitResult) -> list[str]:
    """The paper's trends (workbench.studies.paper) at the study's values and at the fit."""
    if loaded.fit.targets.source != "paper_values":
        return []
    paper = pd.DataFrame([v.model_dump() for v in loaded.study.study.paper_values])
    lines = []
    for label, at in (("the study's values", result.at_default), ("the fit", result.at_best)):
        if at is None or at.summary is None:
            continue
        trends = paper_trends(at.summary, paper)
        if trends:
            behaviour = q2_behaviour(at.summary, paper)
            lines += [f"{trends[0]} at {label}", *trends[1:], *behaviour, ""]
    return lines


def _family_lines(result: FitResult) -> list[str]:
    """Every run of the study on the default and the fitted car, and each scenario's verdict."""
    default, fitted = result.study_default, result.study_fitted
    if default is None or fitted is None:
        return []
    lines = ["## The controllers on the study's and the fitted values", "",
             "Every run of the study (fitted values are used by nothing else unless a study "
             "names them). Recuperated energy [kJ] and max deviation [m]; rank by energy.", "",
             "| scenario | controller | energy default | energy fitted | deviation default | "
             "deviation fitted | rank default | rank fitted |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    verdicts = []
    for scenario, before in default.groupby("scenario", sort=False):
        after = fitted[fitted.scenario == scenario]
        ranks = [list(frame.recuperated_energy_J.rank(ascending=False, method="min"))
                 for frame in (before, after)]  # fmt: skip
        pairs = zip(before.to_dict("records"), after.to_dict("records"), strict=True)
        for i, (b, a) in enumerate(pairs):
            lines.append(
                f"| {scenario} | {b['controller']} {b['tuning']} | "
                f"{b['recuperated_energy_J'] / 1e3:.1f} | {a['recuperated_energy_J'] / 1e3:.1f} | "
                f"{b['max_deviation_m']:.2f} | {a['max_deviation_m']:.2f} | {ranks[0][i]:.0f} | "
                f"{ranks[1][i]:.0f} |"
            )
        verdicts.append(f"- `{scenario}`: default: {verdict(before, _label)}; fitted: "
                        f"{verdict(after, _label)}.")  # fmt: skip
    return [*lines, "", "Verdict per scenario (as the study report's):", "", *verdicts, ""]


def _label(row: pd.Series) -> str:
    return f"{row['controller']} {row['tuning']}"


def _sensitivity_lines(loaded: LoadedFit, s: Sensitivity, title: str) -> list[str]:
    metrics = list(loaded.fit.targets.metrics)
    header = ["row", "metric", *(f"{n} (+{s.step[n]:.3g})" for n in loaded.names)]
    lines = [
        f"## {title}",
        "",
        "Change of each target metric for one step of each parameter (the step in the "
        "parameter's unit in the header).",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for row in loaded.rows:
        for m in metrics:
            cells = [_number(s.changes[n][row.key][m]) for n in loaded.names]
            lines.append(f"| {row.key} | {m} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def _convergence_plot(evaluations: list[Evaluation], default: float, path: Path) -> None:
    objectives = [e.objective for e in evaluations]
    best = [min(objectives[: i + 1]) for i in range(len(objectives))]
    fig, ax = plt.subplots(figsize=(7.5, 3.5))
    shown = [o if o < FAILED_OBJECTIVE else math.nan for o in objectives]
    ax.semilogy(range(len(shown)), shown, ".", color="0.6", label="candidate")
    ax.semilogy(range(len(best)), best, "-", color="C0", label="best so far")
    ax.axhline(default, color="C3", ls="--", lw=1, label="at the study's values")
    ax.set_xlabel("evaluation")
    ax.set_ylabel("objective (sum of squared residuals)")
    legend_outside(ax)  # a legend inside covered candidates (paper_penalties_q2's 13th)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def write_fit(loaded: LoadedFit, result: FitResult, out_dir: Path) -> Path:
    """Write the fit's files into ``out_dir``; return the report's path."""
    assert result.best is not None and result.at_default is not None
    out_dir.mkdir(parents=True, exist_ok=True)
    frame = evaluations_frame(loaded, result.evaluations)
    with atomic_path(out_dir / "evaluations.csv") as tmp:
        frame.to_csv(tmp, index=False)
    paths = {loaded.fit.parameters[n].path: result.best.values[n] for n in loaded.names}
    header = (
        f"# fitted by `workbench fit {loaded.path}` (objective {result.best.objective:.4g});"
        " a study uses these values only by naming them\n"
    )
    with atomic_path(out_dir / "fitted.yaml") as tmp:
        tmp.write_text(header + yaml.safe_dump(paths, sort_keys=False))
    with atomic_path(out_dir / "fitted_params.yaml") as tmp:
        tmp.write_text(
            header + yaml.safe_dump(fitted_params(loaded, result.best.values), sort_keys=False)
        )
    _convergence_plot(result.evaluations, result.at_default.objective, out_dir / "convergence.png")
    spec = loaded.fit.optimiser
    intro = [
        f"# Fit: {loaded.fit.name}",
        "",
        loaded.fit.description,
        "",
        f"Study `{loaded.study.path.name}`; CMA-ES (seed {spec.seed}, sigma0 {spec.sigma0:g} "
        f"of each range) over {len(result.evaluations)} evaluations of a budget of "
        f"{spec.evaluations}; objective at the study's values "
        f"{result.at_default.objective:.4g}, at the fit {result.best.objective:.4g}.",
        "",
        "![convergence](convergence.png)",
        "",
    ]
    lines = [
        *intro,
        *_parameter_lines(loaded, result),
        *_identifiability_lines(loaded, result),
        *_target_lines(loaded, result),
        *_trend_lines(loaded, result),
        *_family_lines(result),
    ]
    if result.sensitivity_best is not None:
        lines += _sensitivity_lines(loaded, result.sensitivity_best, "Local sensitivity at the fit")
    report = out_dir / REPORT_FILE
    with atomic_path(report) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return report
