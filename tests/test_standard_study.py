"""The standard-manoeuvre study with the two baselines: every manoeuvre's outputs land in the
summary, the verdicts follow the standard's conditions, and the report has its sections."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.studies.load import load_study
from workbench.studies.report import write_report
from workbench.studies.runner import run_all

ROOT = Path(__file__).resolve().parents[1]
SECTIONS = ("## Standard manoeuvres: pass/fail", "## Braking in a turn (ISO 7975)",
            "## Sine with dwell (FMVSS 126)", "## Split-mu braking with the driver",
            "## Friction drop in the turn")  # fmt: skip


@pytest.mark.slow
def test_the_standard_study_with_the_baselines(tmp_path):
    loaded = load_study(ROOT / "studies" / "standard.yaml")
    runs = [r for r in loaded.runs if r.controller in ("friction_only", "phased_regen")]
    summary = run_all(runs, tmp_path, jobs=2).set_index(["scenario", "controller"])
    assert set(summary["manoeuvre"]) == {"iso7975", "sine_with_dwell", "split_mu",
                                         "friction_drop"}  # fmt: skip
    # a verdict only where the run follows FMVSS 126; the -style run and the others have none
    judged = summary[summary["verdict"].isin(["pass", "fail"])]
    assert set(judged["standard"]) == {"FMVSS 126"}
    assert summary.loc[("swd_style_mu0.3_5A", "phased_regen"), "standard"] == "FMVSS 126-style"
    # friction-only braking has no stability control: the 6.5A sine with dwell spins it out
    assert summary.loc[("swd_6.5A", "friction_only"), "verdict"] == "fail"
    assert summary.loc[("swd_5A", "phased_regen"), "verdict"] == "pass"
    iso = summary.loc[("iso7975_d2", "phased_regen")]
    assert 0.0 < iso["yaw_rate_ratio_1s"] < 1.0 and iso["recuperated_energy_J"] > 0
    split = summary.loc[("split_mu_d2", "phased_regen")]
    assert split["peak_steer_deg"] > 0.1 and split["mean_decel"] > 1.0
    report = write_report(tmp_path).read_text()
    for section in SECTIONS:
        assert section in report, section
    figures = tmp_path / "figures"
    assert (figures / "swd_5A_yaw_limits.png").is_file()
    assert (figures / "split_mu_d2_heading_and_lateral_deviation.png").is_file()
