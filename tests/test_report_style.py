"""One visual language in the reports (workbench.studies.style): checked on the matplotlib
artists of the rendered figures, every run's curve has its family's colour, no two families
share one in a figure, axes that would hold more than six curves are split by family, and the
time axes start just before the braking onset."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib
import numpy as np
import pandas as pd
import pytest

matplotlib.use("Agg")
from matplotlib.colors import to_hex

from models.layout import WHEEL_LABELS
from workbench.studies import run_figures as report
from workbench.studies.style import (
    FAMILIES,
    LEAD_S,
    MAX_CURVES,
    PALETTE,
    curves,
    family_colour,
)

BRAKING_AT = 14.0
RUNS = [("friction_only", "default"), ("phased_regen", "default"), ("sdre", "Q1"),
        ("sdre", "Q2"), ("two_stage", "energy"), ("two_stage", "stability"),
        ("nmpc", "energy_rti"), ("nmpc", "stability_rti")]  # fmt: skip


def _trace(k: int) -> pd.DataFrame:
    t = np.arange(0.0, 20.0, 0.01)
    braking = t >= BRAKING_AT
    columns = {"t": t, "x": 27.0 * t, "y": 0.01 * k * t**2, "decel_cmd": np.where(braking, 1.18, 0)}
    columns |= {"x_ref": 27.0 * t, "y_ref": 0 * t, "deviation": 0.1 * k * braking * (t - 14)}
    columns |= {f"util_{w}": 0.5 + 0.01 * k + 0 * t for w in WHEEL_LABELS}
    columns |= {m: 100.0 * k * braking for m in report.TORQUES}
    columns |= {"E_braking": 1e3 * (k + 1) * t, "E_recuperated": 500.0 * k * t}
    return pd.DataFrame(columns)


@pytest.fixture(scope="module")
def drawn():
    rows = [(SimpleNamespace(controller=c, tuning=t), f"{c} / {t}", _trace(k))
            for k, (c, t) in enumerate(RUNS)]  # fmt: skip
    runs = curves(rows)
    figures = {kind: draw("s", runs) for kind, draw in report.FIGURES.items()}
    yield runs, figures
    for fig in figures.values():
        matplotlib.pyplot.close(fig)


def test_the_palette_gives_every_registered_family_its_own_colour():
    colours = [family_colour(f) for f in FAMILIES]
    assert len(set(colours)) == len(colours)
    assert all(c in PALETTE for c in colours)


@pytest.mark.parametrize("kind", ["trajectory", "deviation", "tyre_forces"])
def test_each_runs_curve_has_its_familys_colour_and_families_differ(drawn, kind):
    runs, figures = drawn
    family_of = {c.label: c.family for c in runs}
    seen: dict[str, set[str]] = {}
    for ax in figures[kind].axes:
        for line in ax.get_lines():
            family = family_of.get(line.get_label())
            if family is not None:
                seen.setdefault(family, set()).add(to_hex(line.get_color()))
    assert set(seen) == {c.family for c in runs}
    assert all(colours == {family_colour(f)} for f, colours in seen.items()), seen
    assert len({next(iter(c)) for c in seen.values()}) == len(seen)  # no colour shared


def test_the_energy_bars_and_their_labels_have_the_familys_colour(drawn):
    runs, figures = drawn
    (ax,) = figures["energy"].axes
    for tick, c in zip(ax.get_xticklabels(), runs, strict=True):
        assert to_hex(tick.get_color()) == family_colour(c.family)
    bars = [p for p in ax.patches if p.get_height() > 0]
    assert {to_hex(p.get_facecolor()) for p in bars} == {family_colour(c.family) for c in runs}


def test_crowded_axes_are_split_by_family_and_time_starts_before_braking(drawn):
    runs, figures = drawn
    assert len(runs) > MAX_CURVES
    deviation = figures["deviation"].axes
    assert len(deviation) == len({c.family for c in runs})
    for ax in deviation:
        labelled = [line for line in ax.get_lines() if not line.get_label().startswith("_")]
        assert len({c.family for c in runs if c.label in {x.get_label() for x in labelled}}) == 1
        assert ax.get_xlim()[0] == pytest.approx(BRAKING_AT - LEAD_S)
    # the trajectory keeps the whole run
    (trajectory,) = figures["trajectory"].axes
    xs = np.concatenate(
        [line.get_xdata() for line in trajectory.get_lines() if len(line.get_xdata())]
    )
    assert xs.min() == 0.0


def test_a_tuning_keeps_its_line_style_within_a_family_and_tunings_differ(drawn):
    runs, _ = drawn
    sdre = [c for c in runs if c.family == "sdre"]
    assert sdre[0].linestyle != sdre[1].linestyle
    again = curves((SimpleNamespace(controller=c.family, tuning=t), c.label, c.trace)
                   for c, (_, t) in zip(runs, RUNS, strict=True))  # fmt: skip
    assert [c.linestyle for c in again] == [c.linestyle for c in runs]
