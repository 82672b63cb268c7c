"""The robustness study: every family completes every information condition on the paper's
scenarios 2 and 3 (one noise seed), and its report carries the degradation table."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.studies.load import load_study
from workbench.studies.report import write_report
from workbench.studies.runner import run_all

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_every_family_completes_every_condition(tmp_path):
    loaded = load_study(ROOT / "studies" / "robustness.yaml")
    runs = [r for r in loaded.runs if r.seed == 1]
    conditions = set(loaded.study.information)
    assert {r.information_name for r in runs} == conditions
    summary = run_all(runs, tmp_path, jobs=2)
    failed = summary[summary["status"] != "ok"]
    assert failed.empty, failed[["scenario", "controller", "information", "reason"]]
    cells = summary.groupby(["scenario", "controller"])["information"].nunique()
    assert (cells == len(conditions)).all() and len(cells) == 2 * 3
    estimated = summary[summary["info_state"] == "estimated"]
    assert estimated["sideslip_est_rms_deg"].notna().all()
    report = write_report(tmp_path).read_text()
    assert "## Degradation: what the controllers know" in report
    assert (tmp_path / "figures" / "s3_decel_1.72_estimated_state_mu_estimation.png").is_file()
