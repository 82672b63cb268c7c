"""The paper's trends (section 4), checked on a study's summary: one line each, kept or not.

The reproduction is judged on trends, not digits (docs/modelling.md): Q2 deviates less than Q1; the
deviation grows with the deceleration; in scenario 1 both tunings recover about the same
energy; in scenario 2 Q1 recovers far more than Q2 but saturates the front tyres; in scenario 3
the front tyres saturate under Q1. Plus closeness: deviations within a factor 2 of the paper's,
efficiencies within 15 points.
"""

from __future__ import annotations

import pandas as pd

SATURATED_S = 0.1  # "a noticeable time" above 0.95 utilisation [s]


def _mark(ok: bool) -> str:
    return "kept" if ok else "**not kept**"


def paper_trends(summary: pd.DataFrame, paper: pd.DataFrame) -> list[str]:
    """Markdown lines: each trend of the paper with our numbers and whether it holds."""
    sdre = summary[summary.controller == "sdre"].set_index(["scenario", "tuning"])
    scenarios = list(dict.fromkeys(paper.scenario))
    if len(scenarios) < 3 or not {"Q1", "Q2"} <= set(paper.tuning):
        return []
    try:
        dev = {(s, t): sdre.loc[(s, t), "deviation_20s_m"] for s in scenarios for t in ("Q1", "Q2")}
        energy = {(s, t): sdre.loc[(s, t), "recuperated_energy_J"] for s in scenarios
                  for t in ("Q1", "Q2")}  # fmt: skip
        sat = {(s, t): sdre.loc[(s, t), "front_saturated_s"] for s in scenarios
               for t in ("Q1", "Q2")}  # fmt: skip
    except KeyError:
        return []
    s1, s2, s3 = scenarios[:3]
    lines = ["### The paper's trends", ""]
    q2_less = all(dev[(s, "Q2")] < dev[(s, "Q1")] for s in scenarios)
    lines.append(
        f"- Q2 deviates less than Q1 in every scenario: {_mark(q2_less)} ("
        + ", ".join(f"{dev[(s, 'Q2')]:.2f} vs {dev[(s, 'Q1')]:.2f} m" for s in scenarios)
        + ")."
    )
    grows = dev[(s1, "Q1")] < dev[(s2, "Q1")] < dev[(s3, "Q1")]
    lines.append(
        f"- Under Q1 the deviation grows with the deceleration: {_mark(grows)} ("
        + " < ".join(f"{dev[(s, 'Q1')]:.2f}" for s in scenarios)
        + " m)."
    )
    e1 = energy[(s1, "Q1")], energy[(s1, "Q2")]
    close = abs(e1[0] - e1[1]) <= 0.1 * max(e1)
    lines.append(
        f"- Scenario 1: Q1 and Q2 recover within 10 % of each other: {_mark(close)} "
        f"({e1[0] / 1e3:.1f} vs {e1[1] / 1e3:.1f} kJ)."
    )
    ratio = energy[(s2, "Q1")] / energy[(s2, "Q2")]
    lines.append(
        f"- Scenario 2: Q1 recovers at least 1.5x Q2's energy: {_mark(ratio >= 1.5)} "
        f"({ratio:.2f}x; the paper 2.5x)."
    )
    saturation = sat[(s2, "Q1")] >= SATURATED_S and sat[(s3, "Q1")] >= SATURATED_S
    saturation &= sat[(s1, "Q1")] < SATURATED_S
    lines.append(
        f"- Under Q1 the front tyres saturate in scenarios 2 and 3, not in 1: {_mark(saturation)}"
        f" (time above 0.95: {sat[(s1, 'Q1')]:.2f}, {sat[(s2, 'Q1')]:.2f}, "
        f"{sat[(s3, 'Q1')]:.2f} s)."
    )
    merged = paper.merge(summary, on=["scenario", "controller", "tuning"], suffixes=("_paper", ""))
    factor = (merged.deviation_20s_m / merged.deviation_20s_m_paper).between(0.5, 2.0)
    points = (merged.regen_efficiency - merged.regen_efficiency_paper).abs() <= 0.15
    lines.append(
        f"- Deviations within a factor 2 of the paper's: {int(factor.sum())} of {len(merged)}; "
        f"efficiencies within 15 points: {int(points.sum())} of {len(merged)}."
    )
    return lines


EFFICIENCY_POINTS = 0.15  # reading tolerance of a published efficiency [-]
DEVIATION_FACTOR = 2.0  # reading tolerance of a published deviation [x]


def q2_behaviour(summary: pd.DataFrame, paper: pd.DataFrame) -> list[str]:
    """Markdown lines: whether Q2 behaves as the paper's does where it matters, read with the
    tolerances above: in scenario 2 it gives up regeneration to keep the line (its efficiency
    within 15 points of the paper's 23 %), in scenario 3 it keeps the line (its deviation
    within a factor 2 of the paper's 2.8 m)."""
    scenarios = list(dict.fromkeys(paper.scenario))
    if len(scenarios) < 3:
        return []
    keys = ["scenario", "controller", "tuning"]
    merged = paper.merge(summary, on=keys, suffixes=("_paper", "")).set_index(keys)
    s2, s3 = ((s, "sdre", "Q2") for s in scenarios[1:3])
    try:
        eff, eff_paper = (
            float(merged.loc[s2, k]) for k in ("regen_efficiency", "regen_efficiency_paper")
        )
        dev, dev_paper = (
            float(merged.loc[s3, k]) for k in ("deviation_20s_m", "deviation_20s_m_paper")
        )
    except KeyError:
        return []
    gives_up = abs(eff - eff_paper) <= EFFICIENCY_POINTS
    keeps = 1 / DEVIATION_FACTOR <= dev / dev_paper <= DEVIATION_FACTOR
    reached = "reached" if gives_up and keeps else "**not reached**"
    return [
        f"- The paper's Q2 behaviour: {reached}. Scenario 2, Q2 gives up regeneration "
        f"(efficiency within {EFFICIENCY_POINTS * 100:.0f} points of the paper's "
        f"{eff_paper * 100:.1f} %): {_mark(gives_up)} ({eff * 100:.1f} %); scenario 3, Q2 keeps "
        f"its line (deviation within a factor {DEVIATION_FACTOR:g} of the paper's "
        f"{dev_paper:.1f} m): {_mark(keeps)} ({dev:.2f} m)."
    ]
