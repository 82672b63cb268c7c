"""Simulation speed: one 20 s paper scenario, and the paper study with 1 and 2 worker processes.

Run: ``.venv/bin/python benchmarks/simulation.py``. Prints the wall time and real-time factor
of one run (scenario 2 with ``phased_regen``; the closed loop built and compiled beforehand),
the per-sample cost split, and the paper study's wall time with ``--jobs 1`` and ``--jobs 2``
(worker start-up and model builds included). Figures are measurements, not asserted anywhere.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from controllers.registry import CONTROLLERS
from models.build import build_model
from workbench.sim.scenarios import resolve_driver
from workbench.sim.simulator import Simulator
from workbench.studies.load import load_study
from workbench.studies.runner import run_all

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    study = load_study(ROOT / "studies" / "paper.yaml")
    car = build_model()
    start = time.perf_counter()
    simulator = Simulator(car, study.study.simulation)
    print(f"closed loop built (compiled or from cache) in {time.perf_counter() - start:.2f} s")
    run = next(
        r for r in study.runs if r.controller == "phased_regen" and "1.18" in r.scenario.name
    )
    driver = resolve_driver(car, run.scenario)
    spec = CONTROLLERS["phased_regen"]
    walls = []
    for _ in range(5):
        result = simulator.run(driver, spec.build(car, spec.tuning()))
        walls.append(result.wall_time_s)
    wall = statistics.median(walls)
    samples = len(result.trace) - 1
    step = result.trace["solve_time_us"].median()
    print(
        f"one {run.scenario.duration:g} s run ({run.scenario.name}, phased_regen): "
        f"{wall:.3f} s median of 5, real-time factor {run.scenario.duration / wall:.0f}x, "
        f"{1e6 * wall / samples:.0f} µs per 10 ms sample (controller step {step:.0f} µs)"
    )
    for jobs in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            run_all(study.runs, Path(tmp), jobs=jobs)
            elapsed = time.perf_counter() - start
        print(f"paper study, {len(study.runs)} runs, --jobs {jobs}: {elapsed:.2f} s")


if __name__ == "__main__":
    main()
