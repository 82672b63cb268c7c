"""What information costs: the degradation table and the estimation plots of a study with more
than one information condition (:mod:`workbench.sim.information`).

Per scenario, controller and condition: recuperated energy and maximum deviation as mean and
spread (standard deviation) over the noise seeds, and their change from the same controller's
``truth`` run; the VSE's side-slip error, final friction estimate and mean NEES where it ran;
and, per condition, the controllers ranked by energy and by deviation.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from workbench.studies.style import Curve, legend_outside

TRUTH = "truth"
_KEYS = ["scenario", "controller", "tuning", "information"]


def has_conditions(summary: pd.DataFrame) -> bool:
    """Whether the study has more than one information condition."""
    return "information" in summary and summary["information"].nunique() > 1


def degradation(summary: pd.DataFrame) -> pd.DataFrame:
    """One row per scenario x controller x tuning x condition (ok runs only): means and spreads
    over seeds, changes from truth, estimation figures."""
    ok = summary[summary["status"] == "ok"]
    grouped = ok.groupby(_KEYS, sort=False)
    table = grouped.agg(
        runs=("run_id", "size"),
        energy_kJ=("recuperated_energy_J", "mean"),
        energy_sd_kJ=("recuperated_energy_J", "std"),
        deviation_m=("max_deviation_m", "mean"),
        deviation_sd_m=("max_deviation_m", "std"),
        sideslip_est_rms_deg=("sideslip_est_rms_deg", "mean"),
        mu_est_end=("mu_est_end", "mean"),
        mean_nees=("mean_nees", "mean"),
    ).reset_index()
    table[["energy_kJ", "energy_sd_kJ"]] *= 1e-3
    truth = table.loc[table["information"] == TRUTH, [*_KEYS[:3], "energy_kJ", "deviation_m"]]
    base = table.merge(truth, on=_KEYS[:3], how="left", suffixes=("", "_truth"))
    table["energy_change_pct"] = 100.0 * (base["energy_kJ"] / base["energy_kJ_truth"] - 1.0)
    table["deviation_change_m"] = base["deviation_m"] - base["deviation_m_truth"]
    return table


def _fmt(value: Any, fmt: str) -> str:
    return "–" if value is None or not np.isfinite(value) else fmt.format(value)


def _ranking(table: pd.DataFrame) -> list[str]:
    lines = ["Controllers ranked in each condition: by recuperated energy (most first) and by "
             "maximum deviation (least first).", "",
             "| scenario | condition | by energy | by deviation |",
             "|---|---|---|---|"]  # fmt: skip
    for (scenario, condition), group in table.groupby(["scenario", "information"], sort=False):
        by_energy = " > ".join(group.sort_values("energy_kJ", ascending=False)["controller"])
        by_dev = " < ".join(group.sort_values("deviation_m")["controller"])
        lines.append(f"| {scenario} | {condition} | {by_energy} | {by_dev} |")
    return [*lines, ""]


def degradation_lines(summary: pd.DataFrame) -> list[str]:
    """The report's degradation section (Markdown)."""
    table = degradation(summary)
    header = ["scenario", "controller", "condition", "runs", "energy [kJ] (sd)",
              "vs truth [%]", "max deviation [m] (sd)", "vs truth [m]", "side-slip est. RMS [deg]",
              "mu est. at end", "mean NEES"]  # fmt: skip
    lines = ["## Degradation: what the controllers know", "",
             "Mean (standard deviation) over the noise seeds; conditions without an estimator do "
             "not depend on the seed and run once. Changes are from the same controller's "
             "`truth` run.", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]  # fmt: skip
    for row in table.itertuples():
        label = row.controller if row.tuning == "default" else f"{row.controller} / {row.tuning}"
        cells = [
            row.scenario, label, row.information, row.runs,
            f"{_fmt(row.energy_kJ, '{:.1f}')} ({_fmt(row.energy_sd_kJ, '{:.1f}')})",
            _fmt(row.energy_change_pct, "{:+.1f}"),
            f"{_fmt(row.deviation_m, '{:.2f}')} ({_fmt(row.deviation_sd_m, '{:.2f}')})",
            _fmt(row.deviation_change_m, "{:+.2f}"),
            _fmt(row.sideslip_est_rms_deg, "{:.3f}"), _fmt(row.mu_est_end, "{:.3f}"),
            _fmt(row.mean_nees, "{:.1f}"),
        ]  # fmt: skip
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return [*lines, "", *_ranking(table)]


def estimation_figure(
    scenario: str,
    runs: list[Curve],
    path: Path,
    save: Callable[[plt.Figure, Path], None],
) -> bool:
    """Estimated vs true side slip and friction over time for the runs that ran the VSE; False
    (nothing drawn) when none did."""
    runs = [c for c in runs if "v_est" in c.trace and c.trace["v_est"].notna().any()]
    if not runs:
        return False
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 7), sharex=True, layout="constrained")
    for curve in runs:
        c, label, tr = curve.colour, curve.label, curve.trace
        beta = np.degrees(np.arctan2(tr["v"], tr["u_f"]))
        beta_est = np.degrees(np.arctan2(tr["v_est"], tr["u_f_est"]))
        top.plot(tr["t"], beta, color=c, lw=1.2, label=f"{label}: true")
        top.plot(tr["t"], beta_est, "--", color=c, lw=1, label=f"{label}: estimated")
        told = bool((tr["mu_std_est"].fillna(0.0) == 0.0).all())  # mu given, not estimated
        kind = "told (not estimated)" if told else "estimated"
        bottom.plot(tr["t"], tr["mu_est"], color=c, lw=1.2, label=f"{label}: {kind}")
        band = tr["mu_std_est"]
        bottom.fill_between(tr["t"], tr["mu_est"] - band, tr["mu_est"] + band, color=c,
                            alpha=0.12, lw=0)  # fmt: skip
    road = runs[0].trace
    bottom.plot(road["t"], road["mu_mean"], "k", lw=1.5, label="road (mean under the wheels)")
    top.set(ylabel="side slip [deg]", title=f"{scenario}: the VSE's side slip and friction")
    bottom.set(xlabel="t [s]", ylabel="mu [-] (estimate ± 1 sd)", ylim=(0.0, 1.0))
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        legend_outside(ax)
    save(fig, path)
    return True
