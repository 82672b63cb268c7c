"""The comparison at a glance: the verdict is computed from the table's own numbers, and the C
step times come from the study's own runs replayed through the C packages, or from a bench file
given with --bench (a bad one is the one-paragraph error)."""

from __future__ import annotations

import json
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from types import SimpleNamespace

import pandas as pd
import pytest
from typer.testing import CliRunner

from workbench.cli import app
from workbench.studies.glance import C_REPLAY_FILE, C_TIMES_FILE, glance_lines

runner = CliRunner()


def _summary(rows):
    columns = ["scenario", "controller", "tuning", "status", "recuperated_energy_J",
               "max_deviation_m", "max_sideslip_deg", "solve_time_median_us",
               "solve_time_max_us"]  # fmt: skip
    return pd.DataFrame(rows, columns=columns)


def _label(row):
    return f"{row.controller} / {row.tuning}"


def test_the_verdict_is_the_most_energy_within_the_lane_and_says_so_when_none_is(tmp_path):
    summary = _summary([
        ("s1", "sdre", "Q1", "ok", 90e3, 1.4, 1.0, 100, 300),  # most energy, out of the lane
        ("s1", "sdre", "Q2", "ok", 70e3, 0.6, 0.8, 100, 300),
        ("s1", "nmpc", "rti", "ok", 75e3, 0.9, 0.7, 4000, 9000),  # the winner within 1.0 m
        ("s2", "sdre", "Q1", "ok", 50e3, 2.5, 1.0, 100, 300),
        ("s2", "sdre", "Q2", "failed", float("nan"), float("nan"), float("nan"), 100, 300),
        ("s2", "nmpc", "rti", "ok", 40e3, 1.8, 0.7, 4000, 9000),
    ])  # fmt: skip
    text = "\n".join(glance_lines(summary, _label, tmp_path))
    assert "- `s1`: most energy within 1 m: **nmpc / rti** (75.0 kJ, 0.90 m)." in text
    assert "- `s2`: no run stays within 1 m; the closest is nmpc / rti (1.80 m)." in text
    assert "| sdre / Q2 | 70.0 kJ · 0.60 m · 0.80° | failed | – · – | 100 / 300 | – |" in text


def _bench(path, families):
    controllers = {
        name: {"family": family, "python_us": {"median": 1, "p99": 2, "max": 3},
               "c_us": None if c is None else {"median": c[0], "p99": c[0], "max": c[1]}}
        for name, family, c in families
    }  # fmt: skip
    path.write_text(json.dumps({"controllers": controllers}))
    return path


STUDY = """\
name: glance
scenarios:
  - {name: a, speed_kmh: 100, mu: 0.3, duration: 2.0,
     steering: {t_start: 0.2, ramp_s: 0.5, lateral_accel_fraction: 0.6},
     braking: {t_start: 1.0, ramp_s: 0.3, decel: 1.72}}
  - {name: b, speed_kmh: 100, mu: 0.3, duration: 2.0,
     steering: {t_start: 0.2, ramp_s: 0.5, lateral_accel_fraction: 0.6},
     braking: {t_start: 1.0, ramp_s: 0.3, decel: 1.18}}
controllers:
  - name: friction_only
  - name: phased_regen
"""


def test_the_c_column_comes_from_the_bench_file_and_stays_with_the_results(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no results/bench/bench.json of the repository's own
    study, out = tmp_path / "glance.yaml", tmp_path / "out"
    study.write_text(STUDY)
    result = runner.invoke(app, ["run", str(study), "--out", str(out), "--jobs", "1"])
    assert result.exit_code == 0, result.output
    assert "or give a `workbench bench` `bench.json`" in (out / "report.md").read_text()
    bench = _bench(tmp_path / "bench.json", [("friction_only_py", "friction_only", None),
                                             ("phased", "phased_regen", (7.25, 31.0))])  # fmt: skip
    result = runner.invoke(app, ["report", str(out), "--bench", str(bench)])
    assert result.exit_code == 0, result.output
    bench.unlink()  # the times are kept with the results: a re-rendering still shows them
    assert runner.invoke(app, ["report", str(out)]).exit_code == 0
    lines = (out / "report.md").read_text().splitlines()
    phased = next(line for line in lines if line.startswith("| phased_regen"))
    assert phased.endswith("| 7.2 / 31 (bench: phased) |")  # none for friction_only: a dash
    assert next(line for line in lines if line.startswith("| friction_only")).endswith("| – |")


def test_the_c_column_comes_from_results_bench_without_naming_it(tmp_path, monkeypatch):
    """`workbench bench` writes results/bench/bench.json: a study run from the same folder
    finds it, and the report says where its C times come from."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results" / "bench").mkdir(parents=True)
    _bench(
        tmp_path / "results" / "bench" / "bench.json", [("phased", "phased_regen", (7.25, 31.0))]
    )
    (tmp_path / "glance.yaml").write_text(STUDY)
    result = runner.invoke(app, ["run", "glance.yaml", "--out", "out", "--jobs", "1"])
    assert result.exit_code == 0, result.output
    text = (tmp_path / "out" / "report.md").read_text()
    assert "from `results/bench/bench.json`" in text
    phased = next(line for line in text.splitlines() if line.startswith("| phased_regen"))
    assert phased.endswith("| 7.2 / 31 (bench: phased) |")


def test_a_bad_bench_file_is_one_paragraph_and_nothing_is_written(tmp_path):
    study, out = tmp_path / "glance.yaml", tmp_path / "out"
    study.write_text(STUDY)
    (tmp_path / "bench.json").write_text('{"figures": []}')
    result = runner.invoke(
        app, ["run", str(study), "--out", str(out), "--bench", str(tmp_path / "bench.json")]
    )
    assert result.exit_code == 2
    assert "--bench" in result.output and "not the bench.json" in result.output
    assert "Traceback" not in result.output and not out.exists()
    result = runner.invoke(app, ["run", str(study), "--bench", str(tmp_path / "nowhere.json")])
    assert result.exit_code == 2 and "cannot read it" in result.output
    assert not (out / C_TIMES_FILE).exists()


def test_over_seeds_one_row_per_controller_and_condition_and_the_worst_seed_decides(tmp_path):
    """Three seeds: sdre has the most energy on average but one seed leaves the lane, so the
    verdict goes to nmpc, whose every seed stays within it."""
    from workbench.studies.report import _label as report_label

    rows = []
    for seed, (e_sdre, d_sdre, e_nmpc, d_nmpc) in enumerate(
        [(95e3, 0.6, 80e3, 0.8), (97e3, 1.3, 82e3, 0.9), (93e3, 0.7, 78e3, 0.7)]
    ):
        for controller, energy, deviation in (("sdre", e_sdre, d_sdre), ("nmpc", e_nmpc, d_nmpc)):
            rows.append({"scenario": "s1", "controller": controller, "tuning": "t",
                         "information": "estimated", "seed": seed, "status": "ok",
                         "recuperated_energy_J": energy, "max_deviation_m": deviation,
                         "max_sideslip_deg": 1.0 + seed, "solve_time_median_us": 100,
                         "solve_time_max_us": 300 + seed})  # fmt: skip
    rows.append(rows[0] | {"scenario": "s2"})  # a second scenario, one seed
    text = "\n".join(glance_lines(pd.DataFrame(rows), report_label, tmp_path))
    table = [line for line in text.splitlines() if line.startswith("| sdre") or
             line.startswith("| nmpc")]  # fmt: skip
    assert len(table) == 2  # one row per controller and condition, not per seed
    assert ("| sdre / t [estimated] | 95.0 kJ (93.0–97.0) · 1.30 m worst (0.87 mean) · 3.00° · "
            "3 seeds |") in text  # fmt: skip
    assert "- `s1`: most energy within 1 m: **nmpc / t [estimated]** (80.0 kJ, 0.90 m)." in text
    assert "the verdict takes the mean energy" in text


@pytest.mark.parametrize("jobs", ["1", "2"])  # in this process; on the study's worker pool
def test_the_c_column_is_the_study_s_own_run_replayed_through_the_c_package(
    tmp_path, monkeypatch, jobs
):
    """The SDRE's C package replays the study's run with the largest deceleration (scenario
    a); the harness sees exactly the samples the run's Python step made through its step
    Function (every sample but the cold starts) and reproduces its results; the cell says so,
    and a bench file's figure is not used for a row the study measured itself."""
    monkeypatch.chdir(tmp_path)
    _bench(tmp_path / "bench.json", [("sdre_bench", "sdre", (1.0, 2.0)),
                                     ("phased", "phased_regen", (7.25, 31.0))])  # fmt: skip
    (tmp_path / "glance.yaml").write_text(
        STUDY + "  - name: sdre\n    tunings: {Q2: {preset: Q2}}\n"
    )
    args = ["run", "glance.yaml", "--out", "out", "--jobs", jobs, "--bench", "bench.json"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    replayed = json.loads((tmp_path / "out" / C_REPLAY_FILE).read_text())["replayed"]
    assert [(r["controller"], r["tuning"], r["scenario"]) for r in replayed] == [
        ("sdre", "Q2", "a")
    ]
    own = replayed[0]
    assert own["within"] and own["max_rel_error"] < 1e-9 and 0 < own["median_us"] <= own["max_us"]
    trace = pd.read_parquet(tmp_path / "out" / "runs" / f"{own['run_id']}.parquet")
    stepped = trace["controller_status"].isin(["ok", "clipped"]).sum()  # not "restart"
    assert own["samples"] == stepped
    text = (tmp_path / "out" / "report.md").read_text()
    sdre = next(line for line in text.splitlines() if line.startswith("| sdre / Q2"))
    assert sdre.endswith(f"| {own['median_us']:.1f} / {own['max_us']:.0f} (replay: `a`) |")
    phased = next(line for line in text.splitlines() if line.startswith("| phased_regen"))
    assert phased.endswith("| 7.2 / 31 (bench: phased) |")
    assert "C (replay)" in text and "C (bench)" in text


def _replay_specs() -> list:
    """Stand-ins for a study's runs, as :func:`~workbench.deploy.replay.replayed_runs` reads
    them."""

    def spec(i, controller, info, seed, decel, manoeuvre=None):
        scenario = SimpleNamespace(braking=SimpleNamespace(decel=decel), manoeuvre=manoeuvre,
                                   name=f"s{i}")  # fmt: skip
        return SimpleNamespace(run_id=str(i), controller=controller, tuning_name="t",
                               information_name=info, seed=seed, scenario=scenario)  # fmt: skip

    return [spec(0, "sdre", "estimated", 1, 1.72), spec(1, "sdre", "truth", 1, 1.18),
            spec(2, "sdre", "truth", 2, 1.72), spec(3, "sdre", "truth", 1, 1.72),
            spec(4, "sdre", "truth", 1, 2.0), spec(5, "phased_regen", "truth", 1, 1.72),
            spec(6, "nmpc", "estimated", 1, 1.0),
            spec(7, "nmpc", "truth", 1, 3.0, "iso7975")]  # fmt: skip


def test_the_replayed_run_is_the_truth_condition_s_largest_deceleration_first_seed():
    from workbench.deploy.replay import replayed_runs

    specs = _replay_specs()
    ok = {"0", "1", "2", "3", "5", "6", "7"}  # 4 failed
    chosen = replayed_runs(specs, ok)
    assert [s.run_id for s in chosen] == ["3", "6"]  # no C for phased_regen, no manoeuvre
    assert [s.run_id for s in replayed_runs(specs)] == ["4", "6"]


def test_the_c_column_prepares_beside_the_runs_and_replaces_a_choice_that_did_not_end_ok(
    tmp_path, monkeypatch
):
    """Begun on a pool, the C column hands it each controller and tuning's first choice at
    once, before any run has ended; at the end, a choice whose run did not end ok (4) is
    replaced by the next (3), prepared then in this process, while the pool's recording of
    the other (6) is the one replayed."""
    from workbench.deploy import replay

    prepared = []

    def fake_prepared(spec, path):
        prepared.append((spec.run_id, threading.current_thread() is threading.main_thread()))
        return replay.Replayed(spec.controller, spec.tuning_name, spec.run_id,
                               spec.scenario.name, spec.information_name)  # fmt: skip

    monkeypatch.setattr(replay, "_prepared", fake_prepared)
    monkeypatch.setattr(replay, "_replayed", lambda made, *_: replace(made, samples=9))
    steps = []
    with ThreadPoolExecutor(1) as pool, replay.c_column(_replay_specs(), pool, steps.append) as c:
        pool.shutdown(wait=True)  # what the pool was given at the start, done
        assert sorted(prepared) == [("4", False), ("6", False)]
        done = c.finish({"0", "1", "2", "3", "5", "6", "7"}, tmp_path, jobs=2)
    assert prepared[2:] == [("3", True)]
    assert [(r.run_id, r.samples) for r in done] == [("3", 9), ("6", 9)]
    stored = json.loads((tmp_path / C_REPLAY_FILE).read_text())["replayed"]
    assert [r["run_id"] for r in stored] == ["3", "6"]
    assert steps.count("recorded") == 3 and steps.count("replayed") == 2


def test_a_friction_sweep_gets_a_column_per_friction_not_seeds(tmp_path):
    """One scenario swept over mu: each friction is its own column and verdict (not three
    seeds of one), and the worst wheel's ABS and lock times are their own column."""
    summary = _summary([
        ("turn", "sdre", "Q2", "ok", 70e3, 0.6, 0.8, 100, 300),
        ("turn", "nmpc", "rti", "ok", 75e3, 0.9, 0.7, 4000, 9000),
        ("turn", "sdre", "Q2", "ok", 20e3, 0.3, 0.4, 100, 300),
        ("turn", "nmpc", "rti", "ok", 10e3, 1.3, 0.7, 4000, 9000),
    ]).assign(mu=[0.3, 0.3, 0.8, 0.8], decel_cmd=1.72, abs_s=[0.0, 1.5, 0.0, 0.2],
              locked_s=[0.0, 0.0, 0.0, 0.4])  # fmt: skip
    text = "\n".join(glance_lines(summary, _label, tmp_path))
    assert "| controller | `turn · mu 0.3 · 1.72 m/s²` | `turn · mu 0.8 · 1.72 m/s²` |" in text
    assert "seeds" not in text
    assert "- `turn · mu 0.8 · 1.72 m/s²`: most energy within 1 m: **sdre / Q2** (20.0 kJ" in text
    assert (
        "| nmpc / rti | 75.0 kJ · 0.90 m · 0.70° | 10.0 kJ · 1.30 m · 0.70° | 1.50 · 0.40 |" in text
    )
