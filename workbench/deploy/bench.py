"""``workbench bench``: per-step cost of every controller, Python vs generated C, in one run.

Each controller runs the paper's scenario 2 (1.18 m/s^2 while cornering, 20 s); its Python
step times are the run's own (``Command.wall_time_ns``); the same run's steps are replayed
through the controller's generated C package (``harness``, REPEATS times). ipopt to
convergence runs the scenario at 20 Hz (one solve takes ~0.1 s) and has no C. Also: the
simulation's real-time factor (scenario 2, phased_regen) and the paper study's wall time with
two worker processes. Figures are measured here and now, never asserted.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from pydantic import BaseModel, Field

from controllers.registry import CONTROLLERS
from models.build import CarModel
from workbench.deploy import codegen
from workbench.deploy.targets import (
    BRAKE_ECU,
    DRIVEN,
    PLANT_DRIVER,
    VSE_TARGET,
    generate,
    paper_scenario_2,
)
from workbench.files import atomic_path
from workbench.sim.metrics import run_metrics, with_deviation
from workbench.sim.scenarios import resolve_driver
from workbench.sim.simulator import RunResult, SimulationSettings, Simulator
from workbench.studies.load import load_study
from workbench.studies.runner import run_all

REPEATS = 20


@dataclass(frozen=True)
class Entry:
    """One benchmarked step: its name in the report, family (or ``vse``), tuning, rate, C or
    not."""

    name: str
    controller: str
    tuning: dict
    rate_hz: float = 100.0
    generated: bool = True
    note: str = ""


def entries() -> tuple[Entry, ...]:
    """Every family's bench entries (:attr:`controllers.registry.ControllerSpec.bench`), then
    the state estimator's."""
    families = tuple(
        Entry(e.name, spec.name, e.tuning, e.rate_hz, e.generated, e.note)
        for spec in CONTROLLERS.values()
        for e in spec.bench
    )
    vse = Entry(VSE_TARGET, VSE_TARGET, {}, note=DRIVEN[VSE_TARGET].summary)
    brake_ecu = Entry(BRAKE_ECU, BRAKE_ECU, {}, note=DRIVEN[BRAKE_ECU].summary
                      + "; a step is one 5 ms cycle, two per 10 ms sample")  # fmt: skip
    return (*families, vse, brake_ecu)


def percentiles(us: np.ndarray) -> dict[str, float]:
    """Median, 99th percentile and maximum of ``us`` [µs]."""
    return {
        "median": float(np.median(us)),
        "p99": float(np.percentile(us, 99)),
        "max": float(np.max(us)),
    }


def _python_run(car: CarModel, entry: Entry) -> np.ndarray:
    settings = SimulationSettings(controller_rate_hz=entry.rate_hz)
    simulator = Simulator(car, settings)
    driver = resolve_driver(car, paper_scenario_2())
    if entry.controller in DRIVEN:
        target, spec = DRIVEN[entry.controller], CONTROLLERS[PLANT_DRIVER]
        controller = spec.build(car, spec.tuning())
        _, step_us = target.record(target.build(car, settings), controller, simulator, driver)
        assert step_us is not None  # the driven targets time their own steps
        return step_us
    return _controller_run(car, entry).trace["solve_time_us"].dropna().to_numpy()


def _controller_run(car: CarModel, entry: Entry) -> RunResult:
    """The entry's controller (Python) on the paper's scenario 2 at the entry's rate."""
    simulator = Simulator(car, SimulationSettings(controller_rate_hz=entry.rate_hz))
    driver = resolve_driver(car, paper_scenario_2())
    spec = CONTROLLERS[entry.controller]
    return simulator.run(driver, spec.build(car, spec.tuning.model_validate(entry.tuning)))


def closed_loop_figures(entry: Entry, result: RunResult) -> dict:
    """What the entry's choice gives in the closed loop (its ``result`` on scenario 2, Python):
    recuperated energy [kJ], largest deviation [m] and the fallbacks its controller took."""
    dt = 1.0 / entry.rate_hz
    metrics = run_metrics(with_deviation(result.trace, dt), paper_scenario_2().braking.t_start, dt)
    return {
        "energy_kJ": metrics["recuperated_energy_J"] / 1e3,
        "max_deviation_m": metrics["max_deviation_m"],
        "fallbacks": sum(status == "fallback" for status in result.controller_status),
        "status": result.status,
    }


def controller_figures(
    car: CarModel, entry: Entry, folder: Path, repeats: int = REPEATS, count: bool = True
) -> dict:
    """Python and (if generated) C µs per step for one entry, the C replayed ``repeats``
    times, and (``count``) its instructions per step."""
    if not entry.generated and entry.controller not in DRIVEN:
        run = _controller_run(car, entry)
        python_us = run.trace["solve_time_us"].dropna().to_numpy()
        return {"python_us": percentiles(python_us), "c_us": None,
                "closed_loop": closed_loop_figures(entry, run)}  # fmt: skip
    if not entry.generated:
        return {"python_us": percentiles(_python_run(car, entry)), "c_us": None}
    tuning = (
        "default"
        if entry.controller in DRIVEN
        else CONTROLLERS[entry.controller].tuning.model_validate(entry.tuning)
    )
    out = folder / entry.name
    result = generate(car, entry.controller, tuning, out, SimulationSettings(), paper_scenario_2())
    codegen.build(out)
    report = codegen.check(out, repeats)
    python = result.python_us if result.python_us is not None else _python_run(car, entry)
    iterations = result.iterations
    worst = [
        [int(k), float(us), int(iterations[k]) if iterations is not None else None]
        for k, us in report["worst"]
    ]
    figures = {
        "python_us": percentiles(python),
        "c_us": report["us_min"],  # per sample, the fastest of the replays: what targets judge
        "c_us_raw": report["us"],  # every replayed step
        "c_worst": worst,  # [recorded sample, µs (fastest replay), solver iterations]
        "c_max_rel_error": report["max_rel_error"],
    }
    figures |= {"memory_bytes": report["bytes"], "code_bytes": codegen.code_bytes(out)}
    counted = codegen.instructions(out) if count else None
    if counted is not None:
        figures["instructions"] = {k: counted[k] for k in ("mean", "median", "max")}
    if iterations is not None and iterations.any():
        figures["iterations"] = {"median": float(np.median(iterations)),
                                 "max": float(iterations.max())}  # fmt: skip
    if entry.controller not in DRIVEN:  # the package's own run is not kept: run it again
        figures["closed_loop"] = closed_loop_figures(entry, _controller_run(car, entry))
    return figures


def _command(args: list[str]) -> str:
    try:
        return subprocess.run(args, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return ""


def machine() -> dict[str, str]:
    """The machine and library versions the figures were measured with."""
    cpu = platform.processor()
    info = Path("/proc/cpuinfo")
    if info.exists():
        names = [ln for ln in info.read_text().splitlines() if ln.startswith("model name")]
        cpu = names[0].split(":", 1)[1].strip() if names else cpu
    libraries = ("casadi", "numpy", "scipy", "osqp", "clarabel", "control", "qpsolvers")
    compiler = _command(["gcc", "--version"]).splitlines()
    return {
        "cpu": cpu,
        "cores": str(len(os.sched_getaffinity(0))),
        "compiler": compiler[0] if compiler else "none",
        "cflags": codegen.CFLAGS,
        "python": platform.python_version(),
        **{name: version(name) for name in libraries},
    }


# issue 15's sweep for the scaling of study workers: 36 runs of 20 s (the paper's turn, 12
# decelerations, three families whose runs cost about the same)
SWEEP = """\
name: bench_sweep
scenarios:
  - name: turn
    steering: {t_start: 3.0, ramp_s: 1.0, lateral_accel_fraction: 0.6}
    braking: {t_start: 14.0, ramp_s: 0.5, decel: 1.0}
controllers:
  - name: phased_regen
  - name: sdre
    tunings: {Q2: {preset: Q2}}
  - name: two_stage
    tunings: {stability: {preset: stability}}
sweep:
  axes: {scenario.braking.decel: {linspace: [0.3, 1.8, 12]}}
"""


def _study_wall_s(runs: list, jobs: int) -> float:
    """Wall time [s] of ``runs`` on ``jobs`` local workers, into a fresh folder (worker
    start-up included)."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        run_all(runs, Path(tmp), jobs=jobs)
        return time.perf_counter() - start


def simulation_figures(car: CarModel, root: Path) -> dict[str, float]:
    """The simulator's real-time factor (scenario 2, phased_regen, median of 3 runs), the wall
    times [s] of the paper and compare studies on 2 workers, and of :data:`SWEEP` on 1 and on
    2 workers."""
    spec = CONTROLLERS["phased_regen"]
    simulator = Simulator(car, SimulationSettings())
    driver = resolve_driver(car, paper_scenario_2())
    walls = [simulator.run(driver, spec.build(car, spec.tuning())).wall_time_s for _ in range(3)]
    factor = paper_scenario_2().duration / float(np.median(walls))
    with tempfile.TemporaryDirectory() as tmp:
        sweep = Path(tmp) / "sweep.yaml"
        sweep.write_text(SWEEP)
        runs = load_study(sweep).runs
    return {
        "sim_realtime_factor": factor,
        "paper_study_wall_s": _study_wall_s(load_study(root / "studies" / "paper.yaml").runs, 2),
        "compare_study_wall_s": _study_wall_s(
            load_study(root / "studies" / "compare.yaml").runs, 2
        ),
        "sweep_runs": len(runs),
        "sweep_1_worker_s": _study_wall_s(runs, 1),
        "sweep_2_workers_s": _study_wall_s(runs, 2),
    }


UNTIMED = ("sim_realtime_factor", "paper_study_wall_s", "compare_study_wall_s", "sweep_runs",
           "sweep_1_worker_s", "sweep_2_workers_s")  # fmt: skip


def run_bench(
    car: CarModel,
    root: Path,
    out: Path,
    progress=None,
    repeats: int = REPEATS,
    instructions: bool = True,
    studies: bool = True,
) -> dict:
    """Every figure; the C packages are built under ``out / "packages"``, each replayed
    ``repeats`` times (and once under callgrind if ``instructions``); the simulation's and
    the studies' wall times if ``studies`` (else NaN)."""
    controllers = {}
    for entry in entries():
        if progress:
            progress(entry.name)
        figures = controller_figures(car, entry, out / "packages", repeats, instructions)
        controllers[entry.name] = figures | {"family": entry.controller, "tuning": entry.tuning}
    if progress and studies:
        progress("simulation and studies")
    timed = simulation_figures(car, root) if studies else dict.fromkeys(UNTIMED, float("nan"))
    figures = {"controllers": controllers, "repeats": repeats, **timed}
    return figures | {"machine": machine(), "notes": {e.name: e.note for e in entries()}}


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


def _c(figures: dict, name: str, stat: str) -> float:
    return figures["controllers"][name]["c_us"][stat]


def _instructions(figures: dict, name: str) -> float:
    """The mean instructions per step of entry ``name``'s package (NaN: not counted)."""
    counted = figures["controllers"][name].get("instructions")
    return counted["mean"] if counted else float("nan")


def _max_instructions(figures: dict, name: str) -> float:
    """The most instructions of any step of entry ``name``'s package (NaN: not counted)."""
    counted = figures["controllers"][name].get("instructions")
    return counted["max"] if counted else float("nan")


def _ratio(figures: dict, slow: str, slow_kind: str, fast: str, fast_kind: str) -> float:
    c = figures["controllers"]
    return c[slow][slow_kind]["median"] / c[fast][fast_kind]["median"]


def _worst_p99_ratio(figures: dict) -> float:
    return max(f["c_us"]["p99"] / f["c_us"]["median"]
               for f in figures["controllers"].values() if f["c_us"])  # fmt: skip


# issue 15's targets on the C steps' per-sample minima over the replays: (label, the measured
# value, the limit, whether the value must be at most (True) or at least (False) the limit)
TARGETS: tuple[tuple[str, Callable[[dict], float], float, bool], ...] = (
    ("NMPC RTI in C (horizon 20, qrqp), median [µs]", lambda f: _c(f, "nmpc_rti", "median"),
     200.0, True),
    ("NMPC RTI in C (horizon 20, qrqp), max [µs]", lambda f: _c(f, "nmpc_rti", "max"), 1000.0,
     True),
    ("NMPC RTI in C (horizon 20, condensed, DAQP), median [µs]",
     lambda f: _c(f, "nmpc_rti_daqp", "median"), 200.0, True),
    ("NMPC RTI in C (horizon 20, condensed, DAQP), max [µs]",
     lambda f: _c(f, "nmpc_rti_daqp", "max"), 1000.0, True),
    ("NMPC RTI in C (horizon 20, HPIPM), median [µs]",
     lambda f: _c(f, "nmpc_rti_hpipm", "median"), 200.0, True),
    ("NMPC RTI in C (horizon 20, HPIPM), max [µs]", lambda f: _c(f, "nmpc_rti_hpipm", "max"),
     1000.0, True),
    ("NMPC RTI in C (qrqp) vs Python ipopt to convergence, speed-up [x]",
     lambda f: _ratio(f, "nmpc_ipopt", "python_us", "nmpc_rti", "c_us"), 100.0, False),
    ("NMPC RTI in C (HPIPM) vs Python ipopt to convergence, speed-up [x]",
     lambda f: _ratio(f, "nmpc_ipopt", "python_us", "nmpc_rti_hpipm", "c_us"), 100.0, False),
    ("two-stage in C, median [µs]", lambda f: _c(f, "two_stage", "median"), 10.0, True),
    ("two-stage in C, max [µs]", lambda f: _c(f, "two_stage", "max"), 100.0, True),
    ("SDRE in C, median [µs]", lambda f: _c(f, "sdre", "median"), 5.0, True),
    ("SDRE in C, max [µs]", lambda f: _c(f, "sdre", "max"), 50.0, True),
    ("VSE (EKF step) in C, median [µs]", lambda f: _c(f, "vse", "median"), 20.0, True),
    ("every C step, p99 / median (the largest) [x]", _worst_p99_ratio, 2.0, True),
    # issue 24's instruction targets: the µs targets at each package's throughput before it
    ("NMPC RTI in C (horizon 20, qrqp), instructions per step (mean)",
     lambda f: _instructions(f, "nmpc_rti"), 2.8e6, True),
    ("NMPC RTI in C (horizon 20, condensed, DAQP), instructions per step (mean)",
     lambda f: _instructions(f, "nmpc_rti_daqp"), 2.8e6, True),
    ("two-stage in C, instructions per step (mean)", lambda f: _instructions(f, "two_stage"),
     105e3, True),
    ("SDRE in C, instructions per step (mean)", lambda f: _instructions(f, "sdre"), 38e3, True),
    ("VSE (EKF step) in C, instructions per step (mean)", lambda f: _instructions(f, "vse"),
     90e3, True),
    # issue 36's: the brake ECU's local controllers within 20 k instructions per 10 ms sample
    ("brake ECU in C, instructions per 10 ms (two cycles, the largest cycle's)",
     lambda f: 2 * _max_instructions(f, BRAKE_ECU), 20e3, True),
    ("the compare study on 2 workers, wall [s]", lambda f: f["compare_study_wall_s"], 30.0,
     True),
    ("a 36-run sweep of 20-s runs, 2 workers vs 1, speed-up [x]",
     lambda f: f["sweep_1_worker_s"] / f["sweep_2_workers_s"], 1.8, False),
)  # fmt: skip


def markdown(figures: dict) -> str:
    """The figures as the Markdown report ``bench.md``."""

    def cell(p: dict | None) -> str:
        return "-" if p is None else f"{p['median']:.1f} / {p['p99']:.1f} / {p['max']:.1f}"

    lines = [
        "# Benchmark: per-step cost, Python vs generated C",
        "",
        "Paper scenario 2 (1.18 m/s^2 while cornering on mu 0.3, 20 s, 100 Hz unless noted); "
        f"Python: the run's own step times; C: the same steps replayed {figures['repeats']}x "
        "through the "
        "generated package, per sample the fastest of the replays (a single replay's maximum "
        "on a shared, non-real-time machine measures the operating system as much as the "
        "code), every replayed step beside it. µs per step, median / p99 / max.",
        "",
        "| controller | Python µs | C µs (per-sample min) | C µs (every replay) | speed-up "
        "(median) | C max rel. error | note |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, f in figures["controllers"].items():
        c = f["c_us"]
        ratio = f"{f['python_us']['median'] / c['median']:.0f}x" if c else "-"
        error = f"{f['c_max_rel_error']:.1e}" if c else "-"
        lines.append(f"| {name} | {cell(f['python_us'])} | {cell(c)} | "
                     f"{cell(f.get('c_us_raw'))} | {ratio} | {error} | "
                     f"{figures['notes'][name]} |")  # fmt: skip
    lines += ["", "The candidates in the closed loop (the same scenario, Python): what each choice "
              "recovers and how far the car leaves its path, beside its cost.", "",
              "| candidate | Python µs | C µs (per-sample min) | fallbacks | energy [kJ] | "
              "max deviation [m] |", "| --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for name, f in figures["controllers"].items():
        loop = f.get("closed_loop")
        if loop is None:
            continue
        lines.append(f"| {name} | {cell(f['python_us'])} | {cell(f['c_us'])} | "
                     f"{loop['fallbacks']} | {loop['energy_kJ']:.1f} | "
                     f"{loop['max_deviation_m']:.2f} |")  # fmt: skip
    lines += _instruction_lines(figures)
    lines += [
        "",
        "The slowest C samples (recorded sample: µs of its fastest replay, the "
        "solver's iterations there; for the NMPC RTI its QP's iterations, active-set (qrqp) or "
        "interior-point (HPIPM)):",
        "",
    ]
    for name, f in figures["controllers"].items():
        if not f.get("c_worst"):
            continue
        worst = "; ".join(f"{k}: {us:.1f} µs" + (f", {it} it." if it is not None else "")
                          for k, us, it in f["c_worst"])  # fmt: skip
        its = f.get("iterations")
        typical = f" (median {its['median']:.0f}, max {its['max']:.0f} it.)" if its else ""
        lines.append(f"- {name}{typical}: {worst}")
    studies = (
        []
        if np.isnan(figures["sim_realtime_factor"])
        else [
            f"Simulation real-time factor (scenario 2, phased_regen, median of 3): "
            f"{figures['sim_realtime_factor']:.0f}x. Studies (wall time, fresh folders, worker "
            f"start-up included): paper (15 runs, 2 workers) "
            f"{figures['paper_study_wall_s']:.1f} s; compare (33 runs, 2 workers) "
            f"{figures['compare_study_wall_s']:.1f} s; a sweep of {figures['sweep_runs']} runs "
            f"of 20 s (phased_regen, SDRE Q2, two-stage stability x 12 decelerations) "
            f"{figures['sweep_1_worker_s']:.1f} s on 1 worker, "
            f"{figures['sweep_2_workers_s']:.1f} s on 2."
        ]
    )
    lines += [
        "",
        *(studies or ["Simulation and studies: not timed (`--no-studies`)."]),
        "",
        "## Targets (issues 15 and 24; C on the per-sample minima)",
        "",
    ]
    for label, value, limit, at_most in TARGETS:
        measured = value(figures)
        relation = "<=" if at_most else ">="
        if np.isnan(measured):
            lines.append(f"- not measured: {label} (target {relation} {limit:g})")
            continue
        met = measured <= limit if at_most else measured >= limit
        lines.append(f"- {'met' if met else '**missed**'}: {label} {measured:,.1f} "
                     f"(target {relation} {limit:g})")  # fmt: skip
    beside = _ratio(figures, "nmpc_ipopt", "python_us", "nmpc_rti", "python_us")
    lines.append(f"- beside them: the NMPC RTI (qrqp) in Python vs Python ipopt, speed-up "
                 f"{beside:.1f}x")  # fmt: skip
    lines += ["", "## Machine", ""]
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
