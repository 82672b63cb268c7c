"""The report's sections for the standard manoeuvres: a pass/fail matrix, the standards' own
tables, and the signals the standards look at (:mod:`workbench.sim.manoeuvres`)."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from workbench.sim.manoeuvres import YAW_SETTLE_RAD_S
from workbench.sim.standards import FMVSS126_YAW_RATIO_LIMITS
from workbench.studies.style import Curve, curves, legend_outside
from workbench.studies.tables import cell

Label = Callable[[pd.Series], str]
Save = Callable[[plt.Figure, Path], None]
DEG = math.degrees(1.0)

# per manoeuvre: its section title and table columns (summary column, header, scale, format)
SECTIONS: dict[str, tuple[str, list[tuple[str, str, float, str]]]] = {
    "iso7975": (
        "Braking in a turn (ISO 7975)",
        [
            ("decel_cmd", "decel [m/s²]", 1.0, "{:.2f}"),
            ("yaw_rate_ratio_1s", "yaw-rate ratio 1 s", 1.0, "{:.3f}"),
            ("sideslip_1s_deg", "side slip 1 s [deg]", 1.0, "{:.2f}"),
            ("lateral_accel_1s", "a_y 1 s [m/s²]", 1.0, "{:.2f}"),
            ("lateral_accel_ratio_1s", "a_y ratio 1 s", 1.0, "{:.3f}"),
            ("mean_decel_1s", "mean decel 1 s [m/s²]", 1.0, "{:.2f}"),
            ("max_deviation_m", "max deviation [m]", 1.0, "{:.2f}"),
            ("recuperated_energy_J", "recuperated [kJ]", 1e-3, "{:.1f}"),
        ],
    ),
    "sine_with_dwell": (
        "Sine with dwell (FMVSS 126)",
        [
            ("first_yaw_peak", "first yaw peak [deg/s]", DEG, "{:.1f}"),
            ("yaw_ratio_1s", "ratio 1.0 s", 100.0, "{:.1f} %"),
            ("yaw_ratio_1.75s", "ratio 1.75 s", 100.0, "{:.1f} %"),
            ("lateral_displacement_m", "lateral displacement 1.07 s [m]", 1.0, "{:.2f}"),
            ("peak_steer_deg", "peak front wheel angle [deg]", 1.0, "{:.2f}"),
            ("peak_handwheel_deg", "peak hand-wheel angle [deg]", 1.0, "{:.0f}"),
            ("max_sideslip_deg", "max side slip [deg]", 1.0, "{:.1f}"),
            ("recuperated_energy_J", "recuperated [kJ]", 1e-3, "{:.1f}"),
        ],
    ),
    "split_mu": (
        "Split-mu braking with the driver (ISO 14512-style)",
        [
            ("decel_cmd", "decel demand [m/s²]", 1.0, "{:.2f}"),
            ("mean_decel", "mean decel [m/s²]", 1.0, "{:.2f}"),
            ("peak_yaw_rate", "peak yaw rate [deg/s]", DEG, "{:.2f}"),
            ("heading_change_deg", "heading change [deg]", 1.0, "{:.2f}"),
            ("peak_lateral_deviation_m", "peak lateral deviation [m]", 1.0, "{:.2f}"),
            ("peak_steer_deg", "peak front wheel angle [deg]", 1.0, "{:.2f}"),
            ("peak_handwheel_deg", "peak hand-wheel angle [deg]", 1.0, "{:.0f}"),
            ("recuperated_energy_J", "recuperated [kJ]", 1e-3, "{:.1f}"),
        ],
    ),
    "friction_drop": (
        "Friction drop in the turn",
        [
            ("decel_cmd", "decel [m/s²]", 1.0, "{:.2f}"),
            ("max_deviation_m", "max deviation [m]", 1.0, "{:.2f}"),
            ("max_sideslip_deg", "max side slip [deg]", 1.0, "{:.2f}"),
            ("yaw_settling_s", "yaw-error settling [s]", 1.0, "{:.2f}"),
            ("recuperated_energy_J", "recuperated [kJ]", 1e-3, "{:.1f}"),
        ],
    ),
}


# per manoeuvre: the output that says how well the car kept its line or its stability (lower
# is better), by which the report names the leader of each scenario
STABILITY = {
    "iso7975": ("max_deviation_m", "max deviation", "{:.2f} m"),
    "sine_with_dwell": ("max_sideslip_deg", "max side slip", "{:.2f} deg"),
    "split_mu": ("peak_lateral_deviation_m", "peak lateral deviation", "{:.2f} m"),
    "friction_drop": ("max_deviation_m", "max deviation", "{:.2f} m"),
}


def has_manoeuvres(summary: pd.DataFrame) -> bool:
    """Whether the summary has standard-manoeuvre runs."""
    return "manoeuvre" in summary.columns and bool(summary["manoeuvre"].notna().any())


def _outcome(row: pd.Series) -> str:
    """A run's cell in the pass/fail matrix."""
    if row.verdict in ("pass", "fail"):
        return row.verdict.upper()
    return str(row.status)  # "ok", "spin-out" or "failed"


def _matrix(runs: pd.DataFrame, label: Label) -> list[str]:
    scenarios = list(dict.fromkeys(runs["scenario"]))
    header = ["controller", *(f"{s} ({runs[runs.scenario == s].standard.iloc[0]})"
                              for s in scenarios)]  # fmt: skip
    lines = ["## Standard manoeuvres: pass/fail", "",
             "PASS / FAIL by the standard's limits, only where the run follows its conditions "
             "(FMVSS 126: mu >= 0.9, 80 km/h, A at 0.3 g; the yaw-rate limits as commonly "
             "cited, not confirmed from the regulation's text). `ok`: the run finished; the "
             "standard (or its \"-style\" variant) has no limit to judge it by. A spin-out "
             "(side slip beyond the simulator's limit) fails where there is a limit.", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]  # fmt: skip
    for name, group in runs.groupby(runs.apply(label, axis=1), sort=False):
        cells = {row.scenario: _outcome(row) for _, row in group.iterrows()}
        lines.append("| " + " | ".join([name, *(cells.get(s, "") for s in scenarios)]) + " |")
    return [*lines, ""]


def _table(runs: pd.DataFrame, columns: list, label: Label) -> list[str]:
    header = ["scenario", "controller", "standard", *(c[1] for c in columns), "outcome"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for _, row in runs.iterrows():
        cells = [row.scenario, label(row), row.standard]
        cells += [cell(row[col], scale, fmt) for col, _, scale, fmt in columns]
        lines.append("| " + " | ".join([*cells, _outcome(row)]) + " |")
    return [*lines, ""]


def _leaders(runs: pd.DataFrame, kind: str, label: Label) -> list[str]:
    """Per scenario, the run that finished with the lowest stability output and the one that
    recovered the most energy."""
    column, what, fmt = STABILITY[kind]
    lines = []
    for scenario, group in runs[runs["status"] == "ok"].groupby("scenario", sort=False):
        steady = group.iloc[int(np.nanargmin(group[column].abs().to_numpy()))]
        energy = group.nlargest(1, "recuperated_energy_J").iloc[0]
        lines.append(
            f"- `{scenario}`: least {what}: {label(steady)} ({fmt.format(abs(steady[column]))});"
            f" most energy: {label(energy)} ({energy.recuperated_energy_J / 1e3:.1f} kJ)."
        )
    return ["Among the runs that finished:", "", *lines, ""] if lines else []


def _figure(rows: int, title: str) -> tuple[plt.Figure, np.ndarray]:
    fig, axes = plt.subplots(rows, 1, figsize=(8, 3.2 * rows), sharex=True, layout="constrained")
    fig.suptitle(title)
    return fig, np.atleast_1d(axes)


def _curves(runs: list) -> list[Curve]:
    """(label, row, trace) runs in the report's visual language."""
    return curves((row, name, tr) for name, row, tr in runs)


def _yaw_with_limits(scenario: str, runs: list, folder: Path, save: Save) -> str:
    """Yaw rate with each run's FMVSS 126 limits: |r| at 1.0 s and 1.75 s after completion of
    steer within 35 % and 20 % of its first peak."""
    fig, (ax,) = _figure(1, f"{scenario}: yaw rate and the FMVSS 126 limits")
    for c, (_, row, tr) in zip(_curves(runs), runs, strict=True):
        colour = c.colour
        ax.plot(tr["t"], tr["r"] * DEG, color=colour, ls=c.linestyle, label=c.label)
        peak, completion = abs(row.first_yaw_peak), row.steer_completion_s
        for after, limit in FMVSS126_YAW_RATIO_LIMITS.items():
            ax.hlines([limit * peak * DEG, -limit * peak * DEG], completion + after,
                      tr["t"].iloc[-1], colors=colour, linestyles=":", lw=1)  # fmt: skip
    ax.set(xlabel="t [s]", ylabel="yaw rate [deg/s]")
    ax.grid(alpha=0.3)
    legend_outside(ax)
    name = f"{scenario}_yaw_limits.png"
    save(fig, folder / name)
    return name


def _signals(
    scenario: str, runs: list, signals: list[Signal], folder: Path, save: Save, kind: str
) -> str:
    fig, axes = _figure(len(signals), f"{scenario}: {kind}")
    for ax, (ylabel, signal, threshold) in zip(axes, signals, strict=True):
        for c in _curves(runs):
            ax.plot(c.trace["t"], signal(c.trace), color=c.colour, ls=c.linestyle, label=c.label)
        if threshold is not None:
            ax.axhline(threshold, color="k", ls=":", lw=1)
        ax.set(ylabel=ylabel)
        ax.grid(alpha=0.3)
    legend_outside(axes[0])
    axes[-1].set(xlabel="t [s]")
    name = f"{scenario}_{kind.replace(' ', '_')}.png"
    save(fig, folder / name)
    return name


# a plotted signal: axis label, the signal from a run's time series, a limit line (or None)
Signal = tuple[str, Callable[[pd.DataFrame], Any], float | None]
PLOTS: dict[str, tuple[str, list[Signal]]] = {
    "iso7975": (
        "yaw rate and side slip",
        [
            ("yaw rate [deg/s]", lambda tr: tr["r"] * DEG, None),
            ("side slip [deg]", lambda tr: np.degrees(np.arctan2(tr["v"], tr["u_f"])), None),
            ("path deviation [m]", lambda tr: tr["deviation"], None),
        ],
    ),
    "split_mu": (
        "heading and lateral deviation",
        [
            ("heading [deg]", lambda tr: tr["psi"] * DEG, None),
            ("lateral deviation [m]", lambda tr: tr["y"], None),
            ("front wheel angle [deg]", lambda tr: tr["delta"] * DEG, None),
        ],
    ),
    "friction_drop": (
        "yaw-rate error",
        [
            ("|r - r_des| [rad/s]", lambda tr: np.abs(tr["r"] - tr["r_des"]), YAW_SETTLE_RAD_S),
            ("path deviation [m]", lambda tr: tr["deviation"], None),
        ],
    ),
}


def manoeuvre_lines(
    summary: pd.DataFrame, traces: dict[str, pd.DataFrame], folder: Path, label: Label, save: Save
) -> list[str]:
    """The pass/fail matrix, then per manoeuvre its table and plots."""
    runs = summary[summary["manoeuvre"].notna()]
    lines = _matrix(runs, label)
    for kind, (title, columns) in SECTIONS.items():
        group = runs[runs["manoeuvre"] == kind]
        if group.empty:
            continue
        lines += [f"## {title}", "", *_table(group, columns, label)]
        lines += _leaders(group, kind, label)
        for scenario, rows in group.groupby("scenario", sort=False):
            plotted = [(label(row), row, traces[row.run_id]) for _, row in rows.iterrows()
                       if row.run_id in traces]  # fmt: skip
            if not plotted:
                continue
            if kind == "sine_with_dwell":
                name = _yaw_with_limits(str(scenario), plotted, folder, save)
            else:
                what, signals = PLOTS[kind]
                name = _signals(str(scenario), plotted, signals, folder, save, what)
            lines += [f"![{name}](figures/{name})", ""]
    return lines
