"""The bench's figures as files: ``bench.md`` (every step's µs, the slowest samples, the
instructions per step with memory and code, the speed targets met or missed, the machine),
``instructions.csv`` and ``bench.json``; and the ECU model the instruction counts are timed on
(``ecu.yaml`` beside this module)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from pydantic import BaseModel, Field

from workbench.deploy.targets import BRAKE_ECU
from workbench.files import atomic_path


class Ecu(BaseModel):
    """The microcontroller class a step's instruction count is turned into time on
    (``ecu.yaml`` beside this module says which and where its figures come from)."""

    name: str
    clock_hz: float = Field(gt=0.0)
    instructions_per_cycle: float = Field(gt=0.0)
    sample_s: float = Field(gt=0.0)

    def step_ms(self, instructions: float) -> float:
        """The time [ms] ``instructions`` take at the class's clock and throughput."""
        return instructions / (self.clock_hz * self.instructions_per_cycle) * 1e3


def ecu() -> Ecu:
    """The bench's microcontroller class, from ``ecu.yaml``."""
    return Ecu.model_validate(yaml.safe_load((Path(__file__).parent / "ecu.yaml").read_text()))


NAN = float("nan")


def _stat(figures: dict, name: str, kind: str, stat: str) -> float:
    """Statistic ``stat`` of entry ``name``'s figure ``kind`` (``c_us``, ``python_us`` or
    ``instructions``); NaN where the bench did not run the entry or measure that figure."""
    measured = figures["controllers"].get(name, {}).get(kind)
    return measured[stat] if measured else NAN


def _ratio(figures: dict, slow: str, slow_kind: str, fast: str, fast_kind: str) -> float:
    """The median of ``slow``'s ``slow_kind`` over that of ``fast``'s ``fast_kind`` (NaN where
    either was not measured)."""
    return _stat(figures, slow, slow_kind, "median") / _stat(figures, fast, fast_kind, "median")


def _worst_p99_ratio(figures: dict) -> float:
    """The largest p99 / median of the C steps (NaN: none replayed)."""
    ratios = [f["c_us"]["p99"] / f["c_us"]["median"] for f in figures["controllers"].values()
              if f["c_us"]]  # fmt: skip
    return max(ratios, default=NAN)


@dataclass(frozen=True)
class Target:
    """A speed target of the bench: what it measures (``label``, with its unit), how that is
    read off the figures (``value``; NaN where not measured), the ``limit`` and whether the
    value must be at most (``at_most``) or at least the limit."""

    label: str
    value: Callable[[dict], float]
    limit: float
    at_most: bool = True

    def line(self, figures: dict) -> str:
        """The target met, missed or not measured, with the measured value, as the report's
        line."""
        measured = self.value(figures)
        relation = "<=" if self.at_most else ">="
        if np.isnan(measured):
            return f"- not measured: {self.label} (target {relation} {self.limit:g})"
        met = measured <= self.limit if self.at_most else measured >= self.limit
        return (f"- {'met' if met else '**missed**'}: {self.label} {measured:,.1f} "
                f"(target {relation} {self.limit:g})")  # fmt: skip


def _step_us(label: str, entry: str, median: float, worst: float) -> tuple[Target, Target]:
    """Entry ``entry``'s C step within ``median`` and ``worst`` µs (its per-sample minima's
    median and maximum)."""
    return (Target(f"{label}, median [µs]", lambda f: _stat(f, entry, "c_us", "median"),
                   median),
            Target(f"{label}, max [µs]", lambda f: _stat(f, entry, "c_us", "max"),
                   worst))  # fmt: skip


def _mean_instructions(label: str, entry: str, limit: float) -> Target:
    """Entry ``entry``'s C step within ``limit`` instructions per step on average."""
    return Target(f"{label}, instructions per step (mean)",
                  lambda f: _stat(f, entry, "instructions", "mean"), limit)  # fmt: skip


def _ipopt_speed_up(label: str, entry: str) -> Target:
    """Entry ``entry``'s C step at least 100x faster than ipopt to convergence (medians)."""
    return Target(f"{label} vs Python ipopt to convergence, speed-up [x]",
                  lambda f: _ratio(f, "nmpc_ipopt", "python_us", entry, "c_us"), 100.0,
                  at_most=False)  # fmt: skip


# issue 15's targets on the C steps' per-sample minima over the replays, then those of the
# issues named
TARGETS: tuple[Target, ...] = (
    *_step_us("NMPC RTI in C (horizon 20, qrqp)", "nmpc_rti", 200.0, 1000.0),
    *_step_us("NMPC RTI in C (horizon 20, condensed, DAQP)", "nmpc_rti_daqp", 200.0, 1000.0),
    *_step_us("NMPC RTI in C (horizon 20, HPIPM)", "nmpc_rti_hpipm", 200.0, 1000.0),
    _ipopt_speed_up("NMPC RTI in C (qrqp)", "nmpc_rti"),
    _ipopt_speed_up("NMPC RTI in C (HPIPM)", "nmpc_rti_hpipm"),
    *_step_us("two-stage in C", "two_stage", 10.0, 100.0),
    *_step_us("SDRE in C", "sdre", 5.0, 50.0),
    Target("VSE (EKF step) in C, median [µs]", lambda f: _stat(f, "vse", "c_us", "median"), 20.0),
    Target("every C step, p99 / median (the largest) [x]", _worst_p99_ratio, 2.0),
    # issue 24's instruction targets: the µs targets at each package's throughput before it
    _mean_instructions("NMPC RTI in C (horizon 20, qrqp)", "nmpc_rti", 2.8e6),
    _mean_instructions("NMPC RTI in C (horizon 20, condensed, DAQP)", "nmpc_rti_daqp", 2.8e6),
    _mean_instructions("two-stage in C", "two_stage", 105e3),
    _mean_instructions("SDRE in C", "sdre", 38e3),
    _mean_instructions("VSE (EKF step) in C", "vse", 90e3),
    # issue 37's: the condensed NMPC's step within the TC3xx model's 10 ms sample at every
    # sample (3 M), and 2 M on average
    _mean_instructions("NMPC RTI in C (condensed, DAQP), issue 37", "nmpc_rti_daqp", 2e6),
    Target("NMPC RTI in C (condensed, DAQP), instructions per step (max)",
           lambda f: _stat(f, "nmpc_rti_daqp", "instructions", "max"), 3e6),
    # issue 36's: the brake ECU's local controllers within 20 k instructions per 10 ms sample
    Target("brake ECU in C, instructions per 10 ms (two cycles, the largest cycle's)",
           lambda f: 2 * _stat(f, BRAKE_ECU, "instructions", "max"), 20e3),
    Target("the compare study's runs on 2 workers, wall [s]",
           lambda f: f["compare_study_wall_s"], 30.0),
    Target("a 36-run sweep of 20-s runs with its C column, 2 workers vs 1, speed-up [x]",
           lambda f: f["sweep_1_worker_s"] / f["sweep_2_workers_s"], 1.8, at_most=False),
)  # fmt: skip


def _cell(p: dict | None) -> str:
    return "-" if p is None else f"{p['median']:.1f} / {p['p99']:.1f} / {p['max']:.1f}"


def _step_lines(figures: dict) -> list[str]:
    """The table of every step's µs, Python and C, and the candidates' closed loops."""
    lines = [
        "Paper scenario 2 (1.18 m/s^2 while cornering on mu 0.3, 20 s, 100 Hz unless noted); "
        f"Python: the run's own step times; C: the same steps replayed {figures['repeats']}x "
        "through the generated package, per sample the fastest of the replays (a single "
        "replay's maximum on a shared, non-real-time machine measures the operating system as "
        "much as the code), every replayed step beside it. µs per step, median / p99 / max.",
        "",
        "| controller | Python µs | C µs (per-sample min) | C µs (every replay) | speed-up "
        "(median) | C max rel. error | note |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, f in figures["controllers"].items():
        c = f["c_us"]
        ratio = f"{f['python_us']['median'] / c['median']:.0f}x" if c else "-"
        error = f"{f['c_max_rel_error']:.1e}" if c else "-"
        lines.append(f"| {name} | {_cell(f['python_us'])} | {_cell(c)} | "
                     f"{_cell(f.get('c_us_raw'))} | {ratio} | {error} | "
                     f"{figures['notes'][name]} |")  # fmt: skip
    lines += ["", "The candidates in the closed loop (the same scenario, Python): what each choice "
              "recovers and how far the car leaves its path, beside its cost.", "",
              "| candidate | Python µs | C µs (per-sample min) | fallbacks | energy [kJ] | "
              "max deviation [m] |", "| --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for name, f in figures["controllers"].items():
        if (loop := f.get("closed_loop")) is not None:
            lines.append(f"| {name} | {_cell(f['python_us'])} | {_cell(f['c_us'])} | "
                         f"{loop['fallbacks']} | {loop['energy_kJ']:.1f} | "
                         f"{loop['max_deviation_m']:.2f} |")  # fmt: skip
    return lines


def _slowest_lines(figures: dict) -> list[str]:
    """The slowest C samples of each package, with the solver's iterations there."""
    lines = ["", "The slowest C samples (recorded sample: µs of its fastest replay, the solver's "
             "iterations there; for the NMPC RTI its QP's iterations, active-set (qrqp) or "
             "interior-point (HPIPM)):", ""]  # fmt: skip
    for name, f in figures["controllers"].items():
        if not f.get("c_worst"):
            continue
        worst = "; ".join(f"{k}: {us:.1f} µs" + (f", {it} it." if it is not None else "")
                          for k, us, it in f["c_worst"])  # fmt: skip
        its = f.get("iterations")
        typical = f" (median {its['median']:.0f}, max {its['max']:.0f} it.)" if its else ""
        lines.append(f"- {name}{typical}: {worst}")
    return lines


def _studies_line(figures: dict) -> str:
    """The simulation's real-time factor and the studies' wall times, or that they were not
    timed."""
    if np.isnan(figures["sim_realtime_factor"]):
        return "Simulation and studies: not timed (`--no-studies`)."
    return (f"Simulation real-time factor (scenario 2, phased_regen, median of 3): "
            f"{figures['sim_realtime_factor']:.0f}x. Studies (wall time, fresh folders, worker "
            f"start-up included): the runs of paper ({figures['paper_study_runs']} runs, 2 "
            f"workers) {figures['paper_study_wall_s']:.1f} s and compare "
            f"({figures['compare_study_runs']} runs, 2 workers) "
            f"{figures['compare_study_wall_s']:.1f} s; a sweep of {figures['sweep_runs']} runs "
            f"of 20 s (phased_regen, SDRE Q2, two-stage stability x 12 decelerations) run whole "
            f"(its runs, C column and report, the C packages built) "
            f"{figures['sweep_1_worker_s']:.1f} s on 1 worker, "
            f"{figures['sweep_2_workers_s']:.1f} s on 2.")  # fmt: skip


def _target_lines(figures: dict) -> list[str]:
    """Each speed target met or missed, with its measured value."""
    lines = ["", "## Targets (issues 15 and 24; C on the per-sample minima)", ""]
    lines += [target.line(figures) for target in TARGETS]
    beside = _ratio(figures, "nmpc_ipopt", "python_us", "nmpc_rti", "python_us")
    lines.append(f"- beside them: the NMPC RTI (qrqp) in Python vs Python ipopt, speed-up "
                 f"{beside:.1f}x")  # fmt: skip
    return lines


def markdown(figures: dict) -> str:
    """The figures as the Markdown report ``bench.md``."""
    lines = ["# Benchmark: per-step cost, Python vs generated C", "", *_step_lines(figures)]
    lines += _instruction_lines(figures) + _float_lines(figures) + _slowest_lines(figures)
    lines += ["", _studies_line(figures), *_target_lines(figures), "", "## Machine", ""]
    lines += [f"- {k}: `{v}`" for k, v in figures["machine"].items()]
    return "\n".join(lines) + "\n"


def _instruction_lines(figures: dict) -> list[str]:
    """The report's table of instructions per step, memory, code and the ECU estimate."""
    counted = {n: f for n, f in figures["controllers"].items() if f.get("instructions")}
    if not counted:
        return ["", "Instructions per step: not counted (`--no-instructions`, or valgrind is not "
                "installed)."]  # fmt: skip
    target = ecu()
    sample_ms = target.sample_s * 1e3
    lines = [
        "",
        "Instructions per step (valgrind's callgrind on the package's harness replaying its "
        "trace once: x86-64 instructions of the step function and its callees; deterministic for "
        "one binary and trace), the step's static memory (its arguments, results and work "
        "arrays), code and static data (`size`; the package's library, and the linked harness "
        f"with the solver libraries it links), and the time the count would take on "
        f"{target.name} at {target.clock_hz / 1e6:.0f} MHz and {target.instructions_per_cycle:g} "
        f"instructions per cycle (workbench/deploy/ecu.yaml) against the {sample_ms:g} ms "
        "sample:",
        "",
        "| controller | instructions mean / median / max | memory [B] | code: library / harness "
        "[B] | ECU ms (mean / max) | share of the sample (max) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, f in counted.items():
        n, memory, code = f["instructions"], f["memory_bytes"], f.get("code_bytes")
        code_cell = f"{code['library']:,} / {code['harness']:,}" if code else "-"
        worst = target.step_ms(n["max"])
        lines.append(
            f"| {name} | {n['mean']:,.0f} / {n['median']:,.0f} / {n['max']:,} | "
            f"{sum(memory.values()):,} | {code_cell} | {target.step_ms(n['mean']):.2f} / "
            f"{worst:.2f} | {worst / sample_ms:.0%} |"
        )
    return lines


def _float_lines(figures: dict) -> list[str]:
    """The report's table of the single-precision builds beside the double ones."""
    built = {n: f for n, f in figures["controllers"].items() if f.get("float")}
    if not built:
        return []
    target = ecu()
    lines = [
        "",
        "Single precision (`make float`: casadi_real float; the TC3xx's FPU computes in single "
        "precision, docs/c_packages.md): its largest error against the double results of the "
        "trace, each result on its vector's largest magnitude over the trace, and its "
        "instructions per step:",
        "",
        "| controller | float error | within its float tolerance | instructions mean / max "
        "(double: mean / max) | ECU ms max |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, f in built.items():
        single, double = f["float"].get("instructions"), f.get("instructions")
        counts = f"{single['mean']:,.0f} / {single['max']:,}" if single else "-"
        if single and double:
            counts += f" ({double['mean']:,.0f} / {double['max']:,})"
        worst = f"{target.step_ms(single['max']):.2f}" if single else "-"
        lines.append(f"| {name} | {f['float']['max_rel_error']:.2e} | "
                     f"{'yes' if f['float']['ok'] else 'no'} | {counts} | {worst} |")  # fmt: skip
    return lines


INSTRUCTION_COLUMNS = ["entry", "family", "note", "instructions_mean", "instructions_median",
                       "instructions_max", "ecu_ms_mean", "ecu_ms_max"]  # fmt: skip


def instruction_table(figures: dict) -> pd.DataFrame:
    """Per counted entry its C step's instructions per step (mean, median, max over its
    package's trace) and their time [ms] on the bench's ECU model: ``instructions.csv``, the
    machine-independent figure a reference table can hold."""
    target = ecu()
    rows = [
        [name, f["family"], figures["notes"][name], n["mean"], n["median"], n["max"],
         target.step_ms(n["mean"]), target.step_ms(n["max"])]
        for name, f in figures["controllers"].items()
        if (n := f.get("instructions"))
    ]  # fmt: skip
    return pd.DataFrame(rows, columns=INSTRUCTION_COLUMNS)


def write(figures: dict, out: Path) -> Path:
    """Write ``bench.json``, ``instructions.csv`` and ``bench.md`` into ``out``; return the
    report's path."""
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "bench.json") as tmp:
        tmp.write_text(json.dumps(figures, indent=2) + "\n")
    with atomic_path(out / "instructions.csv") as tmp:
        instruction_table(figures).round(4).to_csv(tmp, index=False)
    with atomic_path(out / "bench.md") as tmp:
        tmp.write_text(markdown(figures))
    return out / "bench.md"
