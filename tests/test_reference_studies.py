"""Every study keeps its numbers: each study's summary against the reference table in
``results/reference/<study>_summary.csv``, written at commit c07e05f (before the architecture
refactor of issue 14; timing columns and run ids left out). Refactoring must not move a metric
beyond rounding.

The quick studies and the long ones CI has room for (one to six minutes each on 2 cores: the
standard manoeuvres, the friction sweep, the NMPC with ipopt, the ABS study) run with
``-m slow``, in CI; the two left (three and five minutes: the tuning sweep with its bound, the
robustness study) with ``-m reference`` (docs/testing.md: what they add, and why not in CI)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from workbench.sim.manoeuvres import STANDARD_COLUMNS
from workbench.sim.metrics import DEFINITIONS
from workbench.studies.load import load_study
from workbench.studies.rows import BOUND_COLUMNS, TIMING_COLUMNS
from workbench.studies.runner import run_all

ROOT = Path(__file__).resolve().parents[1]
KEYS = ["scenario", "controller", "tuning", "information", "seed", "mu", "decel_cmd"]
LABELS = {"run_id", "study", "status", "reason", "standard", "verdict", "manoeuvre",
          "info_state", "info_mu", "controller_params"}  # fmt: skip
QUICK = ["smoke", "paper", "compare", "paper_sensitivity", "standard", "sweep_mu", "nmpc", "abs"]
LONG = ["tuning", "robustness"]


def _compare(name: str, tmp_path: Path) -> None:
    reference = pd.read_csv(ROOT / "results" / "reference" / f"{name}_summary.csv")
    loaded = load_study(ROOT / "studies" / f"{name}.yaml")
    summary = run_all(loaded.runs, tmp_path, jobs=2)
    # row by row in the study's run order (sweeps repeat a scenario's name with other values)
    assert len(reference) == len(summary)
    pd.testing.assert_frame_equal(reference[KEYS], summary[KEYS], check_dtype=False)
    merged = summary.join(reference.add_suffix("_ref"))
    for label in ("status", "verdict", "standard"):
        if label in reference.columns:
            assert (merged[label].fillna("") == merged[f"{label}_ref"].fillna("")).all(), label
    numbers = [c for c in reference.columns if c not in LABELS and c not in KEYS]
    known = {*DEFINITIONS, *STANDARD_COLUMNS, *BOUND_COLUMNS, "mu", "decel_cmd", "mu_believed"}
    assert set(numbers) <= known - set(TIMING_COLUMNS), set(numbers) - known
    # the NMPC's closed loops differ across CPUs: its active-set QPs accept results within a
    # KKT tolerance, and rounding can take another path (measured on an AMD EPYC against the
    # machine that wrote the tables: scenario 3, energy_rti, 2.4 J of 228.6 kJ, 2.8 mm of 2.2 m,
    # at most 0.13 % of a metric; the same at the commit before); every other family's rows
    # hold to 1e-9
    nmpc = (merged["controller"] == "nmpc").to_numpy()
    for column in numbers:
        for rows, rtol, atol in ((~nmpc, 1e-9, 1e-9), (nmpc, 5e-3, 1e-6)):
            np.testing.assert_allclose(merged[column][rows], merged[f"{column}_ref"][rows],
                                       rtol=rtol, atol=atol, err_msg=column)  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("name", QUICK)
def test_quick_study_summary_unchanged(name, tmp_path):
    _compare(name, tmp_path)


@pytest.mark.reference
@pytest.mark.parametrize("name", LONG)
def test_long_study_summary_unchanged(name, tmp_path):
    _compare(name, tmp_path)


def test_every_study_has_a_reference_table():
    studies = {path.stem for path in (ROOT / "studies").glob("*.yaml")}
    assert studies == set(QUICK) | set(LONG)
    for name in studies:
        assert (ROOT / "results" / "reference" / f"{name}_summary.csv").is_file(), name
