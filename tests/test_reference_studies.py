"""Every existing study keeps its numbers: the paper and compare studies' summaries against the
reference tables in ``results/reference/``, written at commit ca37346 (before the sensing
chain; timing columns and run ids left out). With ``information: truth`` the controllers must
see exactly what they saw before, so the metrics agree to rounding."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from workbench.sim.metrics import DEFINITIONS
from workbench.studies.load import load_study
from workbench.studies.runner import run_all

ROOT = Path(__file__).resolve().parents[1]
KEYS = ["scenario", "controller", "tuning"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper", "compare"])
def test_study_summary_unchanged(name, tmp_path):
    reference = pd.read_csv(ROOT / "results" / "reference" / f"{name}_summary.csv")
    loaded = load_study(ROOT / "studies" / f"{name}.yaml")
    summary = run_all(loaded.runs, tmp_path, jobs=2)
    merged = reference.merge(summary, on=KEYS, suffixes=("_ref", ""), validate="one_to_one")
    assert len(merged) == len(reference) == len(summary)
    assert (merged["status"] == merged["status_ref"]).all()
    metrics = [c for c in reference.columns if c in DEFINITIONS or c in ("mu", "decel_cmd")]
    assert len(metrics) == len(reference.columns) - len(KEYS) - 3  # all but study, status, reason
    for column in metrics:
        np.testing.assert_allclose(
            merged[column], merged[f"{column}_ref"], rtol=1e-9, atol=1e-9, err_msg=column
        )
