"""The study report: Markdown tables per scenario and plots in the style of the paper's figures.

Rendered from the saved results alone (``summary.csv`` and ``runs/*.parquet``), so
``workbench report DIR`` can re-render it at any time.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import pandas as pd

from models.parameters import load_sensors
from workbench.files import atomic_path
from workbench.sim.metrics import DEFINITIONS
from workbench.studies.brake_report import stopping_lines
from workbench.studies.degradation import degradation_lines, estimation_figure, has_conditions
from workbench.studies.glance import glance_lines
from workbench.studies.paper import paper_trends
from workbench.studies.pareto import friction_sweep_figure, tradeoff_figure, tradeoff_groups
from workbench.studies.run_figures import save, scenario_figures
from workbench.studies.standard_report import has_manoeuvres, manoeuvre_lines
from workbench.studies.store import read_time_series
from workbench.studies.style import (
    curves,
)
from workbench.studies.tables import cell

TABLE_COLUMNS = {
    "recuperated_energy_J": ("recuperated [kJ]", 1e-3, "{:.1f}"),
    "stored_energy_J": ("stored [kJ]", 1e-3, "{:.1f}"),
    "braking_energy_J": ("braking [kJ]", 1e-3, "{:.1f}"),
    "regen_efficiency": ("efficiency [%]", 100.0, "{:.1f}"),
    "deviation_20s_m": ("deviation 20 s [m]", 1.0, "{:.2f}"),
    "max_deviation_m": ("max deviation [m]", 1.0, "{:.2f}"),
    "max_sideslip_deg": ("max side slip [deg]", 1.0, "{:.2f}"),
    "yaw_rate_rms_error": ("yaw-rate RMS error [rad/s]", 1.0, "{:.4f}"),
    "max_tyre_utilisation": ("max tyre utilisation [-]", 1.0, "{:.3f}"),
    "front_saturated_s": ("front saturated [s]", 1.0, "{:.2f}"),
    "solve_time_median_us": ("solve median [µs]", 1.0, "{:.1f}"),
    "solve_time_p99_us": ("solve p99 [µs]", 1.0, "{:.1f}"),
}
BOUND_DEFINITIONS = {
    "energy_bound_J": "the clairvoyant bound: the most electrical energy any controller could "
    "recover over the braking phase at the run's own speed profile and within its maximum "
    "deviation, from one full-horizon optimal-control problem (ipopt on the shared reduced "
    "model, the same actuator and tyre limits; workbench/studies/bound.py)",
    "energy_pct_of_bound": "recuperated_energy_J as a percentage of energy_bound_J",
}
BOUND_TABLE_COLUMNS = {  # studies with ``bound: true``
    "energy_bound_J": ("clairvoyant bound [kJ]", 1e-3, "{:.1f}"),
    "energy_pct_of_bound": ("of bound [%]", 1.0, "{:.1f}"),
}


def _label(row: pd.Series) -> str:
    label = row.controller if row.tuning == "default" else f"{row.controller} / {row.tuning}"
    condition = row.get("information", "truth")
    if isinstance(condition, str) and condition != "truth":
        seed = row.get("seed", math.nan)  # NaN: a row over every seed (glance.over_seeds)
        label += f" [{condition}, seed {int(seed)}]" if pd.notna(seed) else f" [{condition}]"
    return label


PAPER_FILE = "paper_values.csv"
PAPER_METRICS = {
    "deviation_20s_m": ("deviation at 20 s [m]", 1.0, "{:.2f}"),
    "recuperated_energy_J": ("recuperated [kJ]", 1e-3, "{:.1f}"),
    "regen_efficiency": ("efficiency [%]", 100.0, "{:.1f}"),
}


ESTIMATOR_FILE = "estimator.json"


def write_estimator(loaded, out_dir: Path) -> None:
    """Save the VSE's tuning and the sensors of a study whose conditions run the VSE, for the
    report (the tuning is reported with the results it produced)."""
    runs = [r for r in loaded.runs if r.information.uses_estimator]
    if not runs:
        return
    sensors = runs[0].sensors or load_sensors()
    data = {"estimator": runs[0].estimator.model_dump(mode="json"),
            "sensors": sensors.model_dump(mode="json")}  # fmt: skip
    with atomic_path(out_dir / ESTIMATOR_FILE) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n")


def _estimator_lines(out_dir: Path) -> list[str]:
    path = out_dir / ESTIMATOR_FILE
    if not path.is_file():
        return []
    data = json.loads(path.read_text())
    lines = ["### The estimator and the sensors of these runs", "",
             "VSE tuning (controllers/vse.py, `VSETuning`; fixed before the study was run): "
             + ", ".join(f"`{k}` = {v}" for k, v in data["estimator"].items()) + ".", "",
             "| sensor | rate [Hz] | noise (1 sd) | bias (1 sd) | resolution | latency [s] |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for name, spec in data["sensors"].items():
        lines.append(f"| {name} | {spec['rate_hz']:g} | {spec['noise']:g} | {spec['bias']:g} | "
                     f"{spec['resolution']:g} | {spec['latency_s']:g} |")  # fmt: skip
    return [*lines, ""]


def write_paper_values(values: list, out_dir: Path) -> None:
    """Save a study's published values beside its results, for the report's comparison."""
    if not values:
        return
    frame = pd.DataFrame([v.model_dump() for v in values])
    with atomic_path(out_dir / PAPER_FILE) as tmp:
        frame.to_csv(tmp, index=False)


def _paper_comparison(summary: pd.DataFrame, out_dir: Path) -> list[str]:
    path = out_dir / PAPER_FILE
    if not path.exists():
        return []
    paper = pd.read_csv(path)
    merged = paper.merge(summary, on=["scenario", "controller", "tuning"], how="left",
                         suffixes=("_paper", ""))  # fmt: skip
    header = ["scenario", "controller", "tuning"]
    for label, _, _ in PAPER_METRICS.values():
        header += [f"{label} ours", "paper"]
    intro = "The paper's values (section 4) beside ours, same scenario and tuning."
    lines = ["## Beside the paper", "", intro, ""]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for _, row in merged.iterrows():
        cells = [row.scenario, row.controller, row.tuning]
        for name, (_, scale, fmt) in PAPER_METRICS.items():
            cells += [cell(row[name], scale, fmt), cell(row[f"{name}_paper"], scale, fmt)]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    evidence = [*_bookkeeping(merged), "", *_allocation(merged)]
    return [*lines, "", *paper_trends(summary, paper), "", *evidence, ""]


def _bookkeeping(runs: pd.DataFrame) -> list[str]:
    """Evidence for the energy gap: the share of the kinetic energy lost that the brakes take."""
    runs = runs.dropna(subset=["braking_share_of_ke"])
    if runs.empty:
        return []
    shares = [f"{row.scenario} {row.tuning}: {row.braking_share_of_ke:.2f}"
              for row in runs.itertuples()]  # fmt: skip
    return [
        "Braking energy as a share of the kinetic energy lost over the braking phase (each "
        "run's own car): " + "; ".join(shares) + ". The paper's is about 0.7 in all three "
        "scenarios (docs/modelling.md)."
    ]


def _allocation(runs: pd.DataFrame) -> list[str]:
    """Evidence for the allocation: how each run split its braking, and the tyre's envelope
    (run metrics, on each run's own car)."""
    runs = runs.dropna(subset=["motor_share"])
    if runs.empty:
        return []
    rows = [
        f"| {row['scenario']} | {row['tuning']} | {100 * row['motor_share']:.0f} | "
        f"{row['friction_left_minus_right_Nm']:.0f} | {row['front_slip_angle_deg']:.2f} | "
        f"{row['front_envelope']:.3f} | {row['max_tyre_utilisation']:.3f} |"
        for row in runs.to_dict("records")
    ]
    return [
        "How the braking was split over the braking phase: the motor's share of all braking "
        "torque, the mean left-minus-right friction torque (a direct yaw moment to the left "
        "when > 0), the median front slip angle, the largest utilisation the combined-slip "
        "tyre can reach at that slip angle (any longitudinal slip), and the largest front "
        "utilisation reached.",
        "",
        "| scenario | tuning | motor share [%] | left - right friction [N m] | front slip "
        "angle [deg] | tyre envelope at it [-] | max utilisation, any wheel [-] |",
        "|---|---|---|---|---|---|---|",
        *rows,
    ]


MAX_PLOTTED_RUNS = 16  # time-series plots of more runs than this are unreadable


def _tradeoffs(summary: pd.DataFrame, folder: Path) -> list[str]:
    """The Pareto section (tuning sweeps) and the friction-sweep plot, when the study has them
    (manoeuvre runs differ by more than their tuning or friction: left out)."""
    lines = []
    if "manoeuvre" in summary.columns:
        summary = summary[summary["manoeuvre"].isna()]
    groups = tradeoff_groups(summary)
    if groups:
        lines += ["## Energy vs deviation: Pareto fronts", "",
                  "Each controller family's tunings in the same conditions; the line joins the "
                  "runs no other tuning of the family beats on both recuperated energy and "
                  "maximum deviation; stars mark the paper's Q1 and Q2.", ""]  # fmt: skip
        for k, (key, group) in enumerate(groups):
            name = f"pareto_{k}.png"
            lines += tradeoff_figure(key, group, folder / name, save)
            lines += ["", f"![{name}](figures/{name})", ""]
    if friction_sweep_figure(summary, folder / "friction_sweep.png", save):
        lines += ["## Friction sweep", "", "![friction_sweep.png](figures/friction_sweep.png)", ""]
    return lines


def _estimation_plots(summary: pd.DataFrame, traces: dict, folder: Path) -> list[str]:
    """Per scenario and condition, the VSE's estimates of the first seed's runs."""
    lines = []
    first = summary[(summary["status"] == "ok") & (summary["seed"] == summary["seed"].min())]
    for (scenario, condition), group in first.groupby(["scenario", "information"], sort=False):
        runs = curves((row, _label(row).split(" [")[0], traces[row.run_id])
                      for _, row in group.iterrows() if row.run_id in traces)  # fmt: skip
        name = f"{scenario}_{condition}_estimation.png"
        if estimation_figure(f"{scenario}, {condition}", runs, folder / name, save):
            lines += [f"![{name}](figures/{name})", ""]
    return lines


def _scenario_lines(summary: pd.DataFrame, traces: dict, folder: Path) -> list[str]:
    """Per scenario the table of every run and, for at most MAX_PLOTTED_RUNS runs, its
    figures."""
    table = dict(TABLE_COLUMNS)
    if "energy_bound_J" in summary.columns:
        table |= BOUND_TABLE_COLUMNS
    lines: list[str] = []
    for scenario, group in summary.groupby("scenario", sort=False):
        mu, decel = group["mu"].iloc[0], group["decel_cmd"].iloc[0]
        lines += [f"## Scenario `{scenario}` (mu = {mu}, deceleration {decel} m/s²)", ""]
        header = ["controller", "status", *(v[0] for v in table.values())]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        runs = []
        for _, row in group.iterrows():
            cells = [_label(row), row.status] + [
                cell(row[col], scale, fmt) for col, (_, scale, fmt) in table.items()
            ]
            lines.append("| " + " | ".join(str(c) for c in cells) + " |")
            if row.run_id in traces:
                runs.append((row, _label(row), traces[row.run_id]))
        lines.append("")
        if len(runs) > MAX_PLOTTED_RUNS:
            lines += [f"({len(runs)} runs: time-series plots are drawn for at most "
                      f"{MAX_PLOTTED_RUNS} per scenario.)", ""]  # fmt: skip
        elif runs:
            for name in scenario_figures(str(scenario), curves(runs), folder):
                lines += [f"![{name}](figures/{name})", ""]
    return lines


def _closing_lines(summary: pd.DataFrame) -> list[str]:
    """The runs that did not end ok, with their reasons, and every metric's definition."""
    lines = []
    failed = summary[summary["status"] != "ok"]
    if len(failed):
        lines += ["## Runs that spun out or failed", ""]
        for _, row in failed.iterrows():
            lines.append(f"- `{row.run_id}` {row.scenario} / {_label(row)}: {row.reason}")
        lines.append("")
    lines += ["## Definitions", ""]
    lines += [f"- `{name}`: {text}." for name, text in DEFINITIONS.items()]
    if "energy_bound_J" in summary.columns:
        lines += [f"- `{name}`: {text}." for name, text in BOUND_DEFINITIONS.items()]
    return lines


def write_report(out_dir: Path) -> Path:
    """Render ``out_dir/report.md`` and ``out_dir/figures/*.png`` from saved results."""
    summary = pd.read_csv(out_dir / "summary.csv", keep_default_na=True)
    folder = out_dir / "figures"
    folder.mkdir(exist_ok=True)
    study = summary["study"].iloc[0] if len(summary) else out_dir.name
    counts = summary["status"].value_counts()
    lines = [f"# Study `{study}`", "", f"{len(summary)} runs, {int(counts.get('ok', 0))} ok, "
             f"{int(counts.get('spin-out', 0))} spun out, {int(counts.get('failed', 0))} "
             "failed.", ""]  # fmt: skip
    runs_dir = out_dir / "runs"
    traces = {  # BrokenRunError names a time series that does not match its row
        row.run_id: read_time_series(runs_dir, row.run_id).assign(mu=row.mu)
        for _, row in summary.iterrows()
        if (runs_dir / f"{row.run_id}.parquet").exists()
    }
    lines += glance_lines(summary, _label, out_dir)
    lines += stopping_lines(summary, _label)
    lines += _paper_comparison(summary, out_dir)
    lines += _tradeoffs(summary, folder)
    if has_manoeuvres(summary):
        lines += manoeuvre_lines(summary, traces, folder, _label, save)
    if has_conditions(summary):
        lines += degradation_lines(summary)
        lines += _estimator_lines(out_dir)
        lines += _estimation_plots(summary, traces, folder)
    lines += _scenario_lines(summary, traces, folder) + _closing_lines(summary)
    with atomic_path(out_dir / "report.md") as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return out_dir / "report.md"
