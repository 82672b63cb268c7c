"""The comparison at a glance: every controller and tuning against every scenario, and a verdict
per scenario computed from the same numbers."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from workbench.files import atomic_path

# A car 1.8 m wide in a 3.5 m lane has 0.85 m on each side; a controller whose maximum path
# deviation stays within 1.0 m keeps (about) its lane. The verdict's limit, stated in the report.
LANE_DEVIATION_M = 1.0
C_TIMES_FILE = "c_step_times.json"  # in a study's output folder, from `--bench FILE`
C_REPLAY_FILE = "c_replay.json"  # in a study's output folder, from workbench.deploy.replay


def c_step_times(bench: dict) -> dict[str, dict]:
    """Per controller family, the generated C step's median and max [µs] of its first
    ``workbench bench`` entry that has C (bench.json's ``controllers``). ValueError for a file
    that is not a bench.json."""
    entries = bench.get("controllers") if isinstance(bench, dict) else None
    if not isinstance(entries, dict):
        raise ValueError("no 'controllers' figures: not the bench.json of `workbench bench`")
    times: dict[str, dict] = {}
    for name, figures in entries.items():
        family, c = figures.get("family"), figures.get("c_us")
        if family is None:
            raise ValueError(f"entry {name!r} has no 'family': run `workbench bench` again")
        if c is not None and family not in times:
            times[family] = {"entry": name, "median": c["median"], "max": c["max"]}
    return times


def read_c_times(bench_file: Path) -> dict[str, dict]:
    """:func:`c_step_times` of a bench.json file; ValueError naming the file if it is not one."""
    try:
        bench = json.loads(bench_file.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"--bench {bench_file}: cannot read it as JSON ({exc}).") from None
    try:
        return c_step_times(bench)
    except ValueError as exc:
        raise ValueError(f"--bench {bench_file}: {exc}.") from None


def write_c_times(times: dict[str, dict], source: Path, out_dir: Path) -> None:
    """Keep C step times (:func:`read_c_times` of ``source``) beside a study's results
    (``c_step_times.json``), so that every rendering of its report shows them."""
    with atomic_path(out_dir / C_TIMES_FILE) as tmp:
        tmp.write_text(json.dumps({"source": str(source), "families": times}, indent=2) + "\n")


def _c_times(out_dir: Path) -> tuple[dict[str, dict], str] | None:
    path = out_dir / C_TIMES_FILE
    if not path.is_file():
        return None
    stored = json.loads(path.read_text())
    return stored["families"], stored["source"]


def _replayed(out_dir: Path) -> dict[tuple[str, str], dict]:
    """The study's C steps replayed on its own runs (``c_replay.json``), by controller and
    tuning."""
    path = out_dir / C_REPLAY_FILE
    if not path.is_file():
        return {}
    rows = json.loads(path.read_text())["replayed"]
    return {(row["controller"], row["tuning"]): row for row in rows}


def _c_cell(controller: str, tuning: str, replayed: dict, bench: dict) -> str:
    """The C step's median / max [µs] and where it comes from: the study's own run replayed,
    else the family's bench entry, else none."""
    own = replayed.get((controller, tuning))
    if own is not None and not own["reason"]:
        off = own.get("max_torque_error_Nm", math.nan)
        differs = "" if own["within"] else f"; C ≠ Python: torques up to {off:.2g} N m apart"
        run = own["scenario"] + ("" if own["information"] == "truth" else f", {own['information']}")
        return f"{own['median_us']:.1f} / {own['max_us']:.0f} (replay: `{run}`{differs})"
    c = bench.get(controller)
    return f"{c['median']:.1f} / {c['max']:.0f} (bench: {c['entry']})" if c else "–"


PYTHON_STEP = (
    "Python step: the controller's `step` as the study's closed loop calls it, in a worker "
    "process: its compiled CasADi step plus the Python around it (the arguments converted for "
    "each CasADi call, the checks, the bookkeeping; for a two-stage on OSQP or Clarabel the "
    "solver's Python interface), median / max over the scenarios' samples (a worker's first "
    "call loads the compiled code: the max)."
)
C_REPLAYED = (
    "C (replay): the controller's generated C package, its step alone in the package's "
    "harness, replayed on the study's run named (the truth condition's, largest deceleration, "
    "first seed; `workbench.deploy.replay`), per sample the fastest of the replays; it "
    "reproduces the Python step's results there within the package's tolerance unless the "
    "cell says otherwise."
)
SEED_RULE = (
    "Where a condition runs several noise seeds, its row is their distribution: mean energy "
    "(min–max) · the worst seed's deviation (mean) · the worst side slip; the verdict takes "
    "the mean energy among the controllers whose every seed ran and stayed within the lane"
)
GROUP = ["scenario", "controller", "tuning", "information"]
WHEEL_COLUMNS = ("abs_s", "locked_s")  # the worst wheel's time in ABS and its longest lock


def over_seeds(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per scenario, controller, tuning and condition: the mean energy, the worst
    (largest) deviation and side slip over its seeds, their spread, and ``status`` "ok" only
    where every seed's run is (a run per condition without seeds: its own numbers)."""
    runs = runs.copy()
    if "information" not in runs.columns:
        runs["information"] = "truth"
    rows = []
    for _, group in runs.groupby(GROUP, sort=False, dropna=False):
        first = group.iloc[0]
        ok = group[group["status"] == "ok"]
        energy, deviation = ok["recuperated_energy_J"], ok["max_deviation_m"]
        failed = len(group) - len(ok)
        spun = (group["status"] == "spin-out").sum()
        row = first.to_dict() | {
            "seeds": len(group),
            "failed_seeds": failed,
            # "spin-out" where every seed that did not end ok spun out
            "status": "ok" if failed == 0 else "spin-out" if spun == failed else "failed",
            "recuperated_energy_J": energy.mean(),
            "energy_min_J": energy.min(),
            "energy_max_J": energy.max(),
            "max_deviation_m": deviation.max(),
            "deviation_mean_m": deviation.mean(),
            "max_sideslip_deg": ok["max_sideslip_deg"].max(),
            "solve_time_median_us": group["solve_time_median_us"].median(),
            "solve_time_max_us": group["solve_time_max_us"].max(),
            **{name: group[name].max() for name in WHEEL_COLUMNS if name in group},
        }
        row["seed"] = math.nan  # the row is the condition's, whatever its seeds
        if "energy_pct_of_bound" in group:
            row["energy_pct_of_bound"] = ok["energy_pct_of_bound"].mean()
        rows.append(row)
    return pd.DataFrame(rows)


def _cases(runs: pd.DataFrame) -> pd.Series:
    """Each run's case: its scenario, with the friction and the deceleration where a sweep runs
    the scenario at several (a column each, not seeds of one)."""
    scenario = runs["scenario"].astype(str)
    if not {"mu", "decel_cmd"} <= set(runs.columns):
        return scenario
    swept = runs.groupby("scenario")[["mu", "decel_cmd"]].transform("nunique").max(axis=1) > 1
    named = scenario + " · mu " + runs["mu"].map("{:g}".format)
    named += " · " + runs["decel_cmd"].map("{:g}".format) + " m/s²"
    return named.where(swept, scenario)


def _wheels_cell(group: pd.DataFrame) -> str:
    """The row's worst wheel over its scenarios: time in ABS · time locked [s]."""
    abs_s = group["abs_s"].max() if "abs_s" in group else math.nan
    locked = group["locked_s"].max() if "locked_s" in group else math.nan
    return " · ".join("–" if pd.isna(v) else f"{v:.2f}" for v in (abs_s, locked))


def _cell(row: pd.Series) -> str:
    seeds = int(row.get("seeds", 1))
    if row.status != "ok":
        what = "spun out" if row.status == "spin-out" else "failed"
        return what if seeds == 1 else f"{int(row.failed_seeds)} of {seeds} seeds {what}"
    if seeds > 1:
        text = (f"{row.recuperated_energy_J / 1e3:.1f} kJ ({row.energy_min_J / 1e3:.1f}–"
                f"{row.energy_max_J / 1e3:.1f}) · {row.max_deviation_m:.2f} m worst "
                f"({row.deviation_mean_m:.2f} mean) · {row.max_sideslip_deg:.2f}° · "
                f"{seeds} seeds")  # fmt: skip
    else:
        text = (f"{row.recuperated_energy_J / 1e3:.1f} kJ · {row.max_deviation_m:.2f} m · "
                f"{row.max_sideslip_deg:.2f}°")  # fmt: skip
    share = row.get("energy_pct_of_bound", math.nan)
    return text + (f" · {share:.0f} % of bound" if pd.notna(share) else "")


def verdict(group: pd.DataFrame, label: Callable[[pd.Series], str]) -> str:
    """A scenario's verdict: the run with the most energy among those within the lane's
    deviation (or, if none is, the closest), named by ``label``. On :func:`over_seeds`' rows:
    the mean energy, the worst seed's deviation (:data:`SEED_RULE`)."""
    ok = group[(group["status"] == "ok") & (group["max_deviation_m"] <= LANE_DEVIATION_M)]
    if ok.empty:
        closest = group[group["status"] == "ok"].sort_values("max_deviation_m")
        if closest.empty:
            return "every run failed"
        best = closest.iloc[0]
        return (f"no run stays within {LANE_DEVIATION_M:g} m; the closest is {label(best)} "
                f"({best.max_deviation_m:.2f} m)")  # fmt: skip
    best = ok.nlargest(1, "recuperated_energy_J").iloc[0]
    energy = best.recuperated_energy_J / 1e3
    return (f"most energy within {LANE_DEVIATION_M:g} m: **{label(best)}** ({energy:.1f} kJ, "
            f"{best.max_deviation_m:.2f} m)")  # fmt: skip


def _about_steps(replayed: bool, bench_source: str | None) -> list[str]:
    """What the table's step columns hold: the Python step's, and the C step's from the
    study's own replays, from a bench file (``bench_source``), or neither."""
    about = [PYTHON_STEP]
    if replayed:
        about.append(C_REPLAYED)
    if bench_source is not None:
        about.append(f"C (bench): the family's generated step replayed by `workbench bench` "
                     f"on the paper's scenario 2, its bench entry named (from "
                     f"`{bench_source}`).")  # fmt: skip
    if not replayed and bench_source is None:
        about.append("C: `workbench run` replays the study's own runs through each family's C "
                     "package (skipped here), or give a `workbench bench` `bench.json` with "
                     "`--bench`.")  # fmt: skip
    return about


def glance_lines(
    summary: pd.DataFrame, label: Callable[[pd.Series], str], out_dir: Path
) -> list[str]:
    """The section: one row per controller and tuning, one column per scenario (recuperated
    energy, max deviation, max side slip, and the share of the bound where computed), the
    Python step's median / max solve time and the generated C step's (replayed on the study's
    own run, ``c_replay.json``, else from a bench file, :func:`write_c_times`), then the
    verdict of each scenario and the C steps that could not be measured."""
    runs = summary[summary["manoeuvre"].isna()] if "manoeuvre" in summary.columns else summary
    if runs.empty:
        return []
    runs = runs.assign(scenario=_cases(runs))
    if runs["scenario"].nunique() * runs.apply(label, axis=1).nunique() < 2:
        return []
    runs = over_seeds(runs)
    seeded = bool((runs["seeds"] > 1).any())
    scenarios = list(dict.fromkeys(runs["scenario"]))
    stored = _c_times(out_dir)
    c_times, source = stored if stored else ({}, "")
    replayed = _replayed(out_dir)
    header = ["controller", *(f"`{s}`" for s in scenarios), "ABS · locked [s]",
              "Python step median / max [µs]", "C step median / max [µs]"]  # fmt: skip
    about_c = _about_steps(bool(replayed), source if stored else None)
    lines = ["## At a glance", "",
             "Per scenario: recuperated energy · max path deviation · max side slip (and the "
             "share of the clairvoyant bound where computed). ABS · locked: over the scenarios, "
             "the longest time ABS acted on a wheel (– where the brake system's layer does not "
             "run) and the longest stretch a wheel stayed at |kappa| > 0.5 at 15 km/h or "
             "more. " + " ".join(about_c) + (f" {SEED_RULE}." if seeded else ""), "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]  # fmt: skip
    labels = runs.apply(label, axis=1)
    for name, group in runs.groupby(labels, sort=False):
        cells = {row.scenario: _cell(row) for _, row in group.iterrows()}
        timing = (f"{group['solve_time_median_us'].median():.0f} / "
                  f"{group['solve_time_max_us'].max():.0f}")  # fmt: skip
        first = group.iloc[0]
        c_timing = _c_cell(str(first.controller), str(first.tuning), replayed, c_times)
        row = [str(name), *(cells.get(s, "") for s in scenarios), _wheels_cell(group), timing,
               c_timing]  # fmt: skip
        lines.append("| " + " | ".join(row) + " |")
    lines += [
        "",
        f"Verdict per scenario (the limit: a 1.8 m car in a 3.5 m lane has 0.85 m a "
        f"side; {LANE_DEVIATION_M:g} m of maximum deviation keeps about its lane):",
        "",
    ]
    for scenario, group in runs.groupby("scenario", sort=False):
        lines.append(f"- `{scenario}`: {verdict(group, label)}.")
    unmeasured = [r for r in replayed.values() if r["reason"]]
    if unmeasured:
        lines += ["", "C steps not measured:", ""]
        lines += [f"- {r['controller']} / {r['tuning']}: {r['reason']}" for r in unmeasured]
    return [*lines, ""]
