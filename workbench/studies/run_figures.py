"""A scenario's figures in a study's report: the trajectory, the path deviation, the tyre
forces, the torques (with the ABS phases shaded) and the energy, one PNG each, every family in
its colour (:mod:`workbench.studies.style`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd

from models.layout import WHEEL_LABELS
from workbench.files import atomic_path
from workbench.sim.metrics import stretches
from workbench.studies.style import (
    Curve,
    braking_start,
    grid_of,
    legend_outside,
    panels,
    time_window,
)

WHEEL_NAMES = {"1r": "front right", "1l": "front left", "2r": "rear right", "2l": "rear left"}


# the torque channels' colours: the torques plot draws one run per panel, so a channel's
# colour cannot clash with a family's there
TORQUE_COLOURS = ("#0072B2", "#0072B2", "#D55E00", "#D55E00", "#000000")


HATCHES = ("", "//", "..", "xx", "\\\\", "oo", "--", "++")


TORQUES = {
    "M_fr1r": "friction front right",
    "M_fr1l": "friction front left",
    "M_fr2r": "friction rear right",
    "M_fr2l": "friction rear left",
    "M_rb": "motor (both front wheels)",
}


def save(fig: plt.Figure, path: Path) -> None:
    """Write ``fig`` as a PNG at ``path`` (atomically) and close it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)


def _finish(ax: plt.Axes, xlabel: str, ylabel: str, title: str) -> None:
    ax.set(xlabel=xlabel, ylabel=ylabel, title=title)
    ax.grid(alpha=0.3)
    legend_outside(ax)


def _trajectory(scenario: str, runs: list[Curve]) -> plt.Figure:
    """The whole run: each vehicle's path, and from the braking onset its nominal path."""
    fig, ax = plt.subplots(figsize=(8, 5.5), layout="constrained")
    for c in runs:
        tr = c.trace
        ax.plot(tr["x"], tr["y"], color=c.colour, ls=c.linestyle, lw=1.3, label=c.label)
        after = tr["t"] >= braking_start(tr)
        ax.plot(tr.loc[after, "x_ref"], tr.loc[after, "y_ref"], color=c.colour, lw=0.6,
                alpha=0.6)  # fmt: skip
    ax.plot([], [], color="0.4", lw=0.6, label="thin: each run's nominal path from braking on")
    ax.set_aspect("equal", adjustable="datalim")
    _finish(ax, "x [m]", "y [m]", f"{scenario}: trajectory, whole run (cf. paper Fig. 8)")
    return fig


def _over_time(scenario: str, runs: list[Curve], ylabel: str, title: str, draw) -> plt.Figure:
    """``draw(ax, curve)`` for every run, one panel per family where they would crowd, on the
    braking window."""
    groups = panels(runs)
    fig, axes = grid_of(len(groups))
    for ax, (family, group) in zip(axes, groups, strict=True):
        for c in group:
            draw(ax, c)
        ax.set(ylabel=ylabel, title=family or None)
        ax.grid(alpha=0.3)
        legend_outside(ax)
    axes[-1].set(xlabel="t [s]", xlim=time_window(c.trace for c in runs))
    fig.suptitle(f"{scenario}: {title}")
    return fig


def _deviation(scenario: str, runs: list[Curve]) -> plt.Figure:
    def draw(ax: plt.Axes, c: Curve) -> None:
        ax.plot(c.trace["t"], c.trace["deviation"], color=c.colour, ls=c.linestyle, label=c.label)

    title = "deviation from the scenario's reference (cf. paper Figs. 9, 12, 14)"
    return _over_time(scenario, runs, "deviation [m]", title, draw)


def _tyre_forces(scenario: str, runs: list[Curve]) -> plt.Figure:
    """Each wheel's utilisation |F| / (mu Fz), 1 the friction limit (paper Fig. 13 draws the
    force and its maximum; their ratio is what saturates): a column per wheel, a row per family
    where the runs would crowd one axis."""
    groups = panels(runs)
    size = (13, max(2.0 * len(groups), 3.5))
    fig, axes = plt.subplots(len(groups), 4, figsize=size, sharex=True, sharey=True,
                             squeeze=False, layout="constrained")  # fmt: skip
    for row, (family, group) in zip(axes, groups, strict=True):
        for ax, wheel in zip(row, WHEEL_LABELS, strict=True):
            for c in group:
                ax.plot(c.trace["t"], c.trace[f"util_{wheel}"], color=c.colour, ls=c.linestyle,
                        lw=1.1, label=c.label)  # fmt: skip
            ax.axhline(1.0, color="k", lw=0.8, ls=":")
            ax.grid(alpha=0.3)
        row[0].set_ylabel(f"{family}\n|F| / (mu Fz)" if family else "|F| / (mu Fz) [-]")
        legend_outside(row[-1])
    for ax, wheel in zip(axes[0], WHEEL_LABELS, strict=True):
        ax.set_title(WHEEL_NAMES[wheel])
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[-1, -1].set_xlim(time_window(c.trace for c in runs))
    fig.suptitle(f"{scenario}: tyre utilisation per wheel, 1 = the friction limit "
                 "(cf. paper Fig. 13)")  # fmt: skip
    return fig


ABS_PHASES = [f"ecu_phase_{w}" for w in WHEEL_LABELS]


ABS_SHADE: dict[str, Any] = {"color": "0.85", "zorder": 0}


def _shade_abs(ax: plt.Axes, trace: pd.DataFrame) -> bool:
    """Shade the times ABS acts on any wheel (the brake ECU's phase not off), where it ran;
    whether it did."""
    if not set(ABS_PHASES) <= set(trace.columns):
        return False
    active = (trace[ABS_PHASES].fillna(0.0) != 0).any(axis=1).to_numpy()
    t = trace["t"].to_numpy()
    for start, stop in stretches(active):
        ax.axvspan(t[start], t[min(stop, len(t) - 1)], **ABS_SHADE)
    return bool(active.any())


def _torques(scenario: str, runs: list[Curve]) -> plt.Figure:
    fig, axes = plt.subplots(len(runs), 1, figsize=(8, 2.4 * len(runs)), sharex=True,
                             sharey=True, squeeze=False, layout="constrained")  # fmt: skip
    shaded = False
    for ax, c in zip(axes[:, 0], runs, strict=True):
        for (name, text), colour in zip(TORQUES.items(), TORQUE_COLOURS, strict=True):
            # an axle's two wheels share a hue, the left one dashed
            style = {"ls": "--" if "left" in text else "-", "lw": 1.8 if name == "M_rb" else 1.1}
            ax.plot(c.trace["t"], c.trace[name], color=colour, label=text, **style)
        shaded = _shade_abs(ax, c.trace) or shaded
        ax.set(ylabel="torque [N m]")
        ax.set_title(c.label, color=c.colour, fontsize=9)
        ax.grid(alpha=0.3)
    if shaded:  # the shading's key, on the first panel whether it has ABS or not
        axes[0, 0].fill_between([], [], label="ABS acting (any wheel)", **ABS_SHADE)
    legend_outside(axes[0, 0])
    axes[-1, 0].set(xlabel="t [s]", xlim=time_window(c.trace for c in runs))
    fig.suptitle(f"{scenario}: braking torques applied (cf. paper Fig. 15)")
    return fig


def _energy(scenario: str, runs: list[Curve]) -> plt.Figure:
    """Per run over the braking phase: the braking energy (light bar) and what of it was
    recuperated (dark bar, its share written on it), runs grouped by family."""
    fig, ax = plt.subplots(figsize=(max(6.0, 0.55 * len(runs) + 2.5), 4.5), layout="constrained")
    for i, c in enumerate(runs):
        tr = c.trace
        since = tr["t"] >= braking_start(tr)
        base = tr.loc[since].iloc[0] if since.any() else tr.iloc[-1]
        braking = max(float(tr["E_braking"].iloc[-1] - base["E_braking"]), 0.0) / 1e3
        recuperated = max(float(tr["E_recuperated"].iloc[-1] - base["E_recuperated"]), 0.0) / 1e3
        ax.bar(i, braking, color=c.colour, alpha=0.3, width=0.8)
        hatch = HATCHES[c.variant % len(HATCHES)]
        ax.bar(i, recuperated, color=c.colour, width=0.55, hatch=hatch)
        if braking > 0:
            ax.text(i, recuperated, f"{100 * recuperated / braking:.0f} %", ha="center",
                    va="bottom", fontsize=7)  # fmt: skip
    ax.set_xticks(range(len(runs)), [c.label for c in runs], rotation=35, ha="right", fontsize=7)
    for tick, c in zip(ax.get_xticklabels(), runs, strict=True):
        tick.set_color(c.colour)
    ax.bar([0], [0], color="0.5", alpha=0.3, label="braking energy")
    ax.bar([0], [0], color="0.5", label="recuperated (share of braking)")
    ax.set(ylabel="energy over the braking phase [kJ]")
    ax.grid(alpha=0.3, axis="y")
    legend_outside(ax)
    ax.set_title(f"{scenario}: braking and recuperated energy, per run")
    return fig


FIGURES = {
    "trajectory": _trajectory,
    "deviation": _deviation,
    "tyre_forces": _tyre_forces,
    "torques": _torques,
    "energy": _energy,
}


def scenario_figures(scenario: str, runs: list[Curve], folder: Path) -> list[str]:
    """Write the scenario's figures; return their file names."""
    names = []
    for kind, draw in FIGURES.items():
        names.append(f"{scenario}_{kind}.png")
        save(draw(scenario, runs), folder / names[-1])
    return names
