"""Content-addressed, resumable runs: a killed study resumes with only the missing runs, and a
run's id changes exactly when its configuration does."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pandas as pd

from workbench.studies.load import load_study
from workbench.studies.runner import TIMING_COLUMNS

STUDY = """\
name: resume
scenarios:
  - name: a
    steering: {t_start: 0.5, ramp_s: 0.5, lateral_accel_fraction: 0.6}
    braking: {t_start: 2.0, ramp_s: 0.5, decel: 1.18}
    duration: 8.0
controllers:
  - name: sdre
    tunings: {Q1: {Q: [1.0, 0.0, 0.0, 0.0, 0.0]}, Q2: {Q: [1.0, 0.01, 0.01, 0.001, 0.0]}}
  - name: phased_regen
sweep:
  axes: {scenario.braking.decel: [0.58, 1.18, 1.72]}
"""

CLI = [sys.executable, "-c", "from workbench.cli import app; app()"]


def _study(tmp_path, text=STUDY, name="study.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def _run(study, out):
    return subprocess.run([*CLI, "run", str(study), "--out", str(out), "--jobs", "1"],
                          capture_output=True, text=True)  # fmt: skip


def test_a_killed_study_reruns_only_the_missing_runs(tmp_path):
    study = _study(tmp_path)
    total = len(load_study(study).runs)
    out = tmp_path / "killed"
    proc = subprocess.Popen([*CLI, "run", str(study), "--out", str(out), "--jobs", "1"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    runs = out / "runs"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(runs.glob("*.json"))) < 2:
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    survived = {p.name: p.stat().st_mtime_ns for p in runs.glob("*.json")}
    assert 2 <= len(survived) < total, "the kill came too late to test anything"
    resumed = _run(study, out)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(survived)} done already, {total - len(survived)} to run" in " ".join(
        resumed.stderr.split()
    )
    after = {p.name: p.stat().st_mtime_ns for p in runs.glob("*.json")}
    assert len(after) == total
    assert all(after[name] == mtime for name, mtime in survived.items())  # not run again
    fresh = tmp_path / "fresh"
    assert _run(study, fresh).returncode == 0
    a = pd.read_csv(out / "summary.csv").drop(columns=TIMING_COLUMNS)
    b = pd.read_csv(fresh / "summary.csv").drop(columns=TIMING_COLUMNS)
    pd.testing.assert_frame_equal(a, b)
    a, b = (
        pd.read_parquet(d / "summary.parquet").drop(columns=TIMING_COLUMNS) for d in (out, fresh)
    )
    pd.testing.assert_frame_equal(a, b)


def test_one_tuning_value_changes_exactly_its_runs_ids(tmp_path):
    before = load_study(_study(tmp_path))
    changed = STUDY.replace("Q2: {Q: [1.0, 0.01,", "Q2: {Q: [1.0, 0.02,")
    after = load_study(_study(tmp_path, changed, "changed.yaml"))

    def ids(loaded):
        return {(r.scenario.braking.decel, r.controller, r.tuning_name): r.run_id
                for r in loaded.runs}  # fmt: skip

    ids_before, ids_after = ids(before), ids(after)
    assert ids_before.keys() == ids_after.keys()
    moved = {key for key in ids_before if ids_before[key] != ids_after[key]}
    assert moved == {key for key in ids_before if key[2].startswith("Q2")}
    assert len(moved) == 3  # Q2 in each of the three sweep points
    renamed = load_study(_study(tmp_path, STUDY.replace("name: resume", "name: other"), "o.yaml"))
    assert sorted(r.run_id for r in renamed.runs) == sorted(ids_before.values())


def test_a_dask_local_cluster_gives_the_local_summary(tmp_path):
    from workbench.studies.runner import run_all

    loaded = load_study(_study(tmp_path, STUDY.replace("duration: 8.0", "duration: 3.0")))
    local = run_all(loaded.runs, tmp_path / "local", jobs=1)
    dask = run_all(loaded.runs, tmp_path / "dask", jobs=2, executor="dask")
    assert set(local.status) == {"ok"}
    pd.testing.assert_frame_equal(local.drop(columns=TIMING_COLUMNS),
                                  dask.drop(columns=TIMING_COLUMNS))  # fmt: skip
    for run_id in local.run_id:  # the time series too, bit for bit
        a, b = (
            pd.read_parquet(tmp_path / d / "runs" / f"{run_id}.parquet") for d in ("local", "dask")
        )
        pd.testing.assert_frame_equal(
            a.drop(columns="solve_time_us"), b.drop(columns="solve_time_us")
        )
