"""The comparison at a glance: every controller and tuning against every scenario, and a verdict
per scenario computed from the same numbers."""

from __future__ import annotations

import math
from collections.abc import Callable

import pandas as pd

# A car 1.8 m wide in a 3.5 m lane has 0.85 m on each side; a controller whose maximum path
# deviation stays within 1.0 m keeps (about) its lane. The verdict's limit, stated in the report.
LANE_DEVIATION_M = 1.0


def _cell(row: pd.Series) -> str:
    if row.status != "ok":
        return "failed"
    text = (f"{row.recuperated_energy_J / 1e3:.1f} kJ · {row.max_deviation_m:.2f} m · "
            f"{row.max_sideslip_deg:.2f}°")  # fmt: skip
    share = row.get("energy_pct_of_bound", math.nan)
    return text + (f" · {share:.0f} % of bound" if pd.notna(share) else "")


def _verdict(group: pd.DataFrame, label: Callable[[pd.Series], str]) -> str:
    ok = group[(group["status"] == "ok") & (group["max_deviation_m"] <= LANE_DEVIATION_M)]
    if ok.empty:
        closest = group[group["status"] == "ok"].sort_values("max_deviation_m")
        if closest.empty:
            return "every run failed"
        best = closest.iloc[0]
        return (f"no run stays within {LANE_DEVIATION_M:g} m; the closest is {label(best)} "
                f"({best.max_deviation_m:.2f} m)")  # fmt: skip
    best = ok.nlargest(1, "recuperated_energy_J").iloc[0]
    energy = best.recuperated_energy_J / 1e3
    return (f"most energy within {LANE_DEVIATION_M:g} m: **{label(best)}** ({energy:.1f} kJ, "
            f"{best.max_deviation_m:.2f} m)")  # fmt: skip


def glance_lines(summary: pd.DataFrame, label: Callable[[pd.Series], str]) -> list[str]:
    """The section: one row per controller and tuning, one column per scenario (recuperated
    energy, max deviation, max side slip, and the share of the bound where computed), the
    Python step's median / max solve time, then the verdict of each scenario."""
    runs = summary[summary["manoeuvre"].isna()] if "manoeuvre" in summary.columns else summary
    if runs.empty or runs["scenario"].nunique() * runs.apply(label, axis=1).nunique() < 2:
        return []
    scenarios = list(dict.fromkeys(runs["scenario"]))
    header = ["controller", *(f"`{s}`" for s in scenarios), "solve median / max [µs]"]
    lines = ["## At a glance", "",
             "Per scenario: recuperated energy · max path deviation · max side slip (and the "
             "share of the clairvoyant bound where computed). Solve time: the Python step, "
             "median / max over the scenarios' samples (`workbench bench` times the generated "
             "C).", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]  # fmt: skip
    labels = runs.apply(label, axis=1)
    for name, group in runs.groupby(labels, sort=False):
        cells = {row.scenario: _cell(row) for _, row in group.iterrows()}
        timing = (f"{group['solve_time_median_us'].median():.0f} / "
                  f"{group['solve_time_max_us'].max():.0f}")  # fmt: skip
        lines.append("| " + " | ".join([name, *(cells.get(s, "") for s in scenarios), timing])
                     + " |")  # fmt: skip
    lines += [
        "",
        f"Verdict per scenario (the limit: a 1.8 m car in a 3.5 m lane has 0.85 m a "
        f"side; {LANE_DEVIATION_M:g} m of maximum deviation keeps about its lane):",
        "",
    ]
    for scenario, group in runs.groupby("scenario", sort=False):
        lines.append(f"- `{scenario}`: {_verdict(group, label)}.")
    return [*lines, ""]
