"""The NMPC real-time iteration with an iteration budget: fallbacks, closed loop and step cost.

Run: ``.venv/bin/python benchmarks/nmpc_budget.py [--qp-solver hpipm] [--tolerance T]
[BUDGET ...]`` (default budgets 1000 20 10 5 2). Each runs the paper's scenario 2 (1.18 m/s^2
while cornering on mu 0.3, 20 s, 100 Hz) with the ``energy_rti`` tuning, the QP solver named
(qrqp unless told) and ``qp_max_iter`` = BUDGET (the first line: no budget, the solver's own
limit and success flag), and prints the recuperated energy, the
largest deviation, the fallbacks, the Python step's median / p99 / max µs and the 99th
percentile of the accepted QPs' KKT residual. The C step of a budget is
``workbench codegen nmpc`` of the same tuning. Figures are measured, not asserted.
"""

from __future__ import annotations

import argparse

import numpy as np

from controllers.nmpc import NMPC
from controllers.registry import CONTROLLERS
from models.build import build_model
from workbench.deploy.targets import paper_scenario_2
from workbench.sim.metrics import run_metrics, with_deviation
from workbench.sim.scenarios import resolve_driver
from workbench.sim.simulator import SimulationSettings, Simulator


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("budgets", nargs="*", type=int, default=[1000, 20, 10, 5, 2])
    parser.add_argument("--tolerance", type=float, default=None, help="kkt_tolerance")
    parser.add_argument("--qp-solver", default="qrqp", help="qp_solver of the tuning")
    options = parser.parse_args()
    car = build_model()
    simulator = Simulator(car, SimulationSettings())
    driver = resolve_driver(car, paper_scenario_2())
    base = (
        CONTROLLERS["nmpc"].preset("energy_rti").model_copy(update={"qp_solver": options.qp_solver})
    )
    if options.tolerance is not None:
        base = base.model_copy(update={"kkt_tolerance": options.tolerance})
    print(f"{'budget':>6s} {'energy kJ':>9s} {'max dev m':>9s} {'fallbacks':>9s} "
          f"{'step µs median / p99 / max':>28s} {'KKT q99':>9s}")  # fmt: skip
    for budget in [None, *options.budgets]:
        controller = NMPC(car, base.model_copy(update={"qp_max_iter": budget}))
        result = simulator.run(driver, controller)
        trace = with_deviation(result.trace, 0.01)
        metrics = run_metrics(trace, driver.braking_start, 0.01)
        steps = trace["solve_time_us"].dropna().to_numpy()
        residual = trace.get("stat_kkt_residual")
        q99 = f"{np.nanquantile(residual, 0.99):9.1e}" if residual is not None else f"{'-':>9s}"
        timing = f"{np.median(steps):.0f} / {np.percentile(steps, 99):.0f} / {steps.max():.0f}"
        print(f"{budget or '-':>6} {metrics['recuperated_energy_J'] / 1e3:9.3f} "
              f"{metrics['max_deviation_m']:9.4f} {controller.failures:9d} {timing:>28s} "
              f"{q99}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
