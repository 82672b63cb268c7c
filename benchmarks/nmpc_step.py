"""NMPC per-step cost and closed-loop result, ipopt vs RTI, horizons 10 / 20 / 40.

Run: ``.venv/bin/python benchmarks/nmpc_step.py``. Each configuration runs scenario 3 of the
paper compressed to 4 s (steer at 0.5 s, brake 1.72 m/s^2 at 1.5 s), controller at 20 Hz.
Prints median / p99 / max ms per step, for RTI also the median of its two phases (preparation:
linearise at the shifted plan; feedback: the QP with the measured state), solver failures, and
the run's recuperated energy and largest deviation, so the cost of speed is visible. Figures are
measurements, not asserted.
"""

from __future__ import annotations

import numpy as np

from controllers.nmpc import NMPC, NMPCTuning
from models.build import build_model
from workbench.sim.metrics import run_metrics, with_deviation
from workbench.sim.scenarios import BrakingProfile, Scenario, SteeringProfile, resolve_driver
from workbench.sim.simulator import SimulationSettings, Simulator


def main() -> None:
    car = build_model()
    simulator = Simulator(car, SimulationSettings(controller_rate_hz=20.0))
    scenario = Scenario(
        name="s3_short",
        steering=SteeringProfile(t_start=0.5, lateral_accel_fraction=0.6),
        braking=BrakingProfile(t_start=1.5, decel=1.72),
        duration=4.0,
    )
    driver = resolve_driver(car, scenario)
    header = f"{'solver':6s} {'N':>3s} {'median':>8s} {'p99':>8s} {'max':>8s} ms"
    print(header + "  prep/feedback ms  fails  recup kJ  max dev m")
    for solver in ("ipopt", "rti"):
        for horizon in (10, 20, 40):
            controller = NMPC(car, NMPCTuning(solver=solver, horizon=horizon))
            result = simulator.run(driver, controller)
            trace = result.trace.iloc[:-1]
            ms = trace["solve_time_us"].to_numpy() / 1e3
            phases = "        -        "
            if solver == "rti":
                prep, feedback = (
                    np.median(trace[f"stat_{k}_us"]) / 1e3 for k in ("preparation", "feedback")
                )
                phases = f"{prep:8.1f} {feedback:8.1f}"
            m = run_metrics(with_deviation(result.trace, 0.05), driver.braking_start, 0.05)
            print(
                f"{solver:6s} {horizon:3d} {np.median(ms):8.1f} {np.percentile(ms, 99):8.1f} "
                f"{ms.max():8.1f}  {phases}  {controller.failures:4d}  "
                f"{m['recuperated_energy_J'] / 1e3:8.1f}  {m['max_deviation_m']:9.2f}"
            )


if __name__ == "__main__":
    main()
