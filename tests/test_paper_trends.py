"""The paper-trend checker reads a summary the way the issue states the trends."""

from __future__ import annotations

import pandas as pd

from workbench.studies.paper import paper_trends, q2_behaviour


def frame(dev, energy, saturated):
    rows = []
    for i, s in enumerate(("s1", "s2", "s3")):
        for t in ("Q1", "Q2"):
            row = {"scenario": s, "controller": "sdre", "tuning": t, "regen_efficiency": 0.5}
            row |= {"deviation_20s_m": dev[t][i], "recuperated_energy_J": energy[t][i]}
            rows.append(row | {"front_saturated_s": saturated[t][i]})
    return pd.DataFrame(rows)


def paper():
    return frame({"Q1": [1.5, 3.8, 10.2], "Q2": [1.1, 1.8, 2.8]},
                 {"Q1": [7e4, 1.2e5, 4e4], "Q2": [7e4, 4.8e4, 4.7e4]},
                 {"Q1": [0, 1, 1], "Q2": [0, 0, 0]})  # fmt: skip


def test_the_paper_itself_keeps_its_trends():
    lines = paper_trends(paper().assign(front_saturated_s=[0, 0, 1, 0, 1, 0]), paper())
    assert len(lines) == 8
    assert sum("**not kept**" in line for line in lines) == 0
    assert "6 of 6" in lines[-1]


def test_broken_trends_are_reported():
    ours = frame({"Q1": [1.0, 0.5, 30.0], "Q2": [2.0, 0.4, 3.0]},
                 {"Q1": [7e4, 1.0e5, 4e4], "Q2": [5e4, 9e4, 4.7e4]},
                 {"Q1": [0.5, 0.0, 1.0], "Q2": [0, 0, 0]})  # fmt: skip
    text = "\n".join(paper_trends(ours, paper()))
    assert text.count("**not kept**") == 5
    assert "Q2 deviates less than Q1 in every scenario: **not kept**" in text
    assert "1.11x" in text


def test_the_paper_q2_behaviour_is_read_with_its_tolerances():
    """Reached by the paper itself; lost by a Q2 that keeps regenerating in scenario 2 (its
    efficiency 16 points above the paper's) or drifts in scenario 3 (2.1x the paper's 2.8 m)."""
    assert "reached" in q2_behaviour(paper(), paper())[0]
    assert "**not reached**" not in q2_behaviour(paper(), paper())[0]
    regenerating = paper()
    regenerating.loc[3, "regen_efficiency"] = 0.66
    assert "**not reached**" in q2_behaviour(regenerating, paper())[0]
    drifting = paper()
    drifting.loc[5, "deviation_20s_m"] = 2.1 * 2.8
    line = q2_behaviour(drifting, paper())[0]
    assert "**not reached**" in line and "5.88 m" in line
