"""Trade-off views of a study: energy vs path deviation with Pareto fronts, and friction sweeps.

A run is on its family's Pareto front if no other run of the family, in the same conditions
(scenario, mu, deceleration), recovers at least as much energy at no more deviation with one of
the two strictly better. The paper's two SDRE weightings (tunings ``Q1`` and ``Q2``) are marked.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from workbench.studies.style import LINE_STYLES, family_colour, legend_outside, variants

ENERGY = "recuperated_energy_J"
DEVIATION = "max_deviation_m"
PAPER_TUNINGS = ("Q1", "Q2")
CONDITIONS = ["scenario", "mu", "decel_cmd"]


def pareto_mask(deviation: np.ndarray, energy: np.ndarray) -> np.ndarray:
    """True where no other point has deviation <= and energy >= with one strictly better."""
    d, e = np.asarray(deviation, float), np.asarray(energy, float)
    mask = np.ones(len(d), dtype=bool)
    for i in range(len(d)):
        dominated = (d <= d[i]) & (e >= e[i]) & ((d < d[i]) | (e > e[i]))
        mask[i] = not dominated.any()
    return mask


def tradeoff_groups(summary: pd.DataFrame) -> list[tuple[tuple, pd.DataFrame]]:
    """Conditions in which some controller family has three or more tunings (ok runs)."""
    ok = summary[summary["status"] == "ok"].dropna(subset=[ENERGY, DEVIATION])
    groups = []
    for key, group in ok.groupby(CONDITIONS, sort=False):
        if group.groupby("controller")["tuning"].nunique().max() >= 3:
            groups.append((key, group))
    return groups


def tradeoff_figure(key: tuple, group: pd.DataFrame, path: Path, save) -> list[str]:
    """Energy vs deviation per family, fronts joined, paper tunings marked; Markdown lines."""
    fig, ax = plt.subplots(figsize=(7.5, 5))
    lines = []
    for family, runs in group.groupby("controller", sort=False):
        mask = pareto_mask(runs[DEVIATION].to_numpy(), runs[ENERGY].to_numpy())
        colour = family_colour(str(family))
        ax.plot(runs[DEVIATION], runs[ENERGY] / 1e3, "o", alpha=0.45, color=colour, label=family)
        front = runs[mask].sort_values(DEVIATION)
        ax.plot(front[DEVIATION], front[ENERGY] / 1e3, "-", color=colour, lw=1.5)
        points = zip(front.tuning, front[DEVIATION], front[ENERGY], strict=True)
        names = ", ".join(f"{t} ({d:.2f} m, {e / 1e3:.1f} kJ)" for t, d, e in points)
        lines.append(f"- {family}: {int(mask.sum())} of {len(runs)} runs on the front: {names}")
        if family == "sdre":
            for tuning in PAPER_TUNINGS:
                paper = runs[runs.tuning == tuning]
                if len(paper):
                    ax.plot(paper[DEVIATION], paper[ENERGY] / 1e3, "*", ms=16, mfc="none",
                            color="k")  # fmt: skip
                    ax.annotate(f"paper {tuning}", (paper[DEVIATION].iloc[0],
                                paper[ENERGY].iloc[0] / 1e3), textcoords="offset points",
                                xytext=(6, 6))  # fmt: skip
    scenario, mu, decel = key
    ax.set_xlabel("max path deviation [m]")
    ax.set_ylabel("recuperated energy [kJ]")
    ax.set_title(f"{scenario}, mu = {mu:g}, {decel:g} m/s²: energy vs deviation (— front)")
    ax.grid(alpha=0.3)
    legend_outside(ax)
    save(fig, path)
    plt.close(fig)
    return lines


def friction_sweep_figure(summary: pd.DataFrame, path: Path, save) -> bool:
    """Energy and deviation vs mu, one column per deceleration, one line per controller and
    tuning (same colour in every panel); False if mu does not vary."""
    ok = summary[summary["status"] == "ok"]
    if ok["mu"].nunique() < 2:
        return False
    decels = sorted(ok["decel_cmd"].unique())
    pairs = list(zip(ok.controller, ok.tuning, strict=True))
    number = dict(zip(pairs, variants(pairs), strict=True))
    fig, axes = plt.subplots(2, len(decels), figsize=(4.2 * len(decels), 7), sharex=True,
                             squeeze=False)  # fmt: skip
    for j, decel in enumerate(decels):
        for (controller, tuning), runs in ok[ok.decel_cmd == decel].groupby(
            ["controller", "tuning"]
        ):
            runs = runs.sort_values("mu")
            label = f"{controller}/{tuning}"
            line = LINE_STYLES[number[(controller, tuning)] % len(LINE_STYLES)]
            style = {"color": family_colour(controller), "ls": line, "marker": "o", "ms": 4}
            axes[0, j].plot(runs["mu"], runs[ENERGY] / 1e3, label=label, **style)
            axes[1, j].plot(runs["mu"], runs[DEVIATION], **style)
        axes[0, j].set_title(f"{decel:g} m/s²")
        axes[1, j].set_xlabel("road friction mu")
    axes[0, 0].set_ylabel("recuperated energy [kJ]")
    axes[1, 0].set_ylabel("max path deviation [m]")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    legend_outside(axes[0, -1])
    fig.suptitle("friction sweep (failed runs left out)")
    save(fig, path)
    plt.close(fig)
    return True
