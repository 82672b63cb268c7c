"""One visual language for every figure of every report: a colour per controller family, a line
style per tuning, the legend outside the axes, small multiples where curves would crowd, time
axes on the part of the run where something happens.

- **Colour = family**, from the Okabe-Ito palette (Okabe and Ito, "Color Universal Design",
  2008: eight colours told apart with every common colour-vision deficiency), fixed by the
  family's place in the registry (:data:`controllers.registry.CONTROLLERS`), so a family has
  the same colour in every figure of every study.
- **Line style = tuning** (and information condition and seed), in the order they first appear
  in the study's summary, so one study's figures agree.
- **Small multiples**: where more than :data:`MAX_CURVES` curves would share an axis, one
  panel per family.
- **Time window**: from :data:`LEAD_S` before the braking onset to the end of the run; the
  trajectory plot shows the whole run.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import matplotlib.pyplot as plt
import pandas as pd

from controllers.registry import CONTROLLERS

# Okabe-Ito, black last (it is the road, limits and references' colour in these figures)
PALETTE = ("#0072b2", "#e69f00", "#009e73", "#d55e00", "#cc79a7", "#56b4e9", "#f0e442", "#000000")
FAMILIES = tuple(CONTROLLERS)
LINE_STYLES: tuple[Any, ...] = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 3)),
                                (0, (8, 2)), (0, (3, 1, 1, 1)))  # fmt: skip
MAX_CURVES = 6  # more on one axis and they cannot be told apart: one panel per family
LEAD_S = 1.0  # the time axes start this long before the braking onset [s]


def family_colour(family: str) -> str:
    """The family's colour: the same in every figure of every study."""
    if family in FAMILIES:
        return PALETTE[FAMILIES.index(family) % len(PALETTE)]
    # a family the registry does not list (an old study's): after the registry's, by its name
    return PALETTE[(len(FAMILIES) + sum(map(ord, family))) % (len(PALETTE) - 1)]


@dataclass(frozen=True)
class Curve:
    """One run as a figure draws it: ``variant`` numbers its family's tunings (conditions,
    seeds) in the order they came."""

    label: str
    family: str
    colour: str
    variant: int
    trace: pd.DataFrame

    @property
    def linestyle(self) -> Any:
        """The variant's line style."""
        return LINE_STYLES[self.variant % len(LINE_STYLES)]


def variants(keys: Iterable[tuple[str, Any]]) -> list[int]:
    """For each (family, variant key): its variant's number within its family, in the order
    the keys first come."""
    seen: dict[str, list[Any]] = {}
    numbers = []
    for family, key in keys:
        known = seen.setdefault(family, [])
        if key not in known:
            known.append(key)
        numbers.append(known.index(key))
    return numbers


def curves(rows: Iterable[tuple[Any, str, pd.DataFrame]]) -> list[Curve]:
    """(summary row, label, time series) -> curves; a family's variants are its runs' tunings,
    conditions and seeds."""
    rows = list(rows)
    keys = [(str(row.controller), (row.tuning, getattr(row, "information", "truth"),
                                   getattr(row, "seed", 0))) for row, _, _ in rows]  # fmt: skip
    return [Curve(label, family, family_colour(family), number, trace)
            for (row, label, trace), (family, _), number in zip(rows, keys, variants(keys),
                                                                 strict=True)]  # fmt: skip


def panels(all_curves: list[Curve]) -> list[tuple[str, list[Curve]]]:
    """One panel of every curve, or one per family (in registry order) where they would crowd."""
    if len(all_curves) <= MAX_CURVES:
        return [("", all_curves)]

    def order(family: str) -> tuple[int, str]:
        return (FAMILIES.index(family) if family in FAMILIES else len(FAMILIES), family)

    families = sorted({c.family for c in all_curves}, key=order)
    return [(f, [c for c in all_curves if c.family == f]) for f in families]


def braking_start(trace: pd.DataFrame) -> float:
    """The first sample with a deceleration demand [s] (the run's end without one)."""
    braking = trace.loc[trace["decel_cmd"] > 0, "t"]
    return float(braking.iloc[0]) if len(braking) else float(trace["t"].iloc[-1])


def time_window(traces: Iterable[pd.DataFrame]) -> tuple[float, float]:
    """From :data:`LEAD_S` before the earliest braking onset to the latest end [s]."""
    traces = list(traces)
    start = min(braking_start(tr) for tr in traces)
    end = max(float(tr["t"].iloc[-1]) for tr in traces)
    if start >= end:  # no braking: the whole run
        return float(min(tr["t"].iloc[0] for tr in traces)), end
    return max(0.0, start - LEAD_S), end


def legend_outside(ax: plt.Axes, **kwargs: Any) -> None:
    """The axes' legend to their right, where it covers no curve."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False, **kwargs)


def grid_of(n: int, width: float = 8.0, height: float = 2.4) -> tuple[plt.Figure, list]:
    """A column of ``n`` panels sharing their axes."""
    fig, axes = plt.subplots(n, 1, figsize=(width, max(height * n, 3.2)), sharex=True,
                             sharey=True, squeeze=False, layout="constrained")  # fmt: skip
    return fig, list(axes[:, 0])
