"""Two-stage per-step cost: LQR (scheduled) + QP allocation, by QP solver and API.

Run: ``.venv/bin/python benchmarks/two_stage_step.py``. Records one paper run (scenario 2,
stability tuning), then replays its states through fresh controllers with OSQP and Clarabel,
each through ``qpsolvers.solve_qp`` (set up every call) and through the solver's persistent
API, and with CasADi's qrqp inside the step Function (what ``workbench codegen`` emits). Prints
median / p99 / max µs per whole step. Figures are measurements, not asserted.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controllers.base import ControlContext, Reference
from controllers.two_stage import TwoStage, TwoStageTuning
from models.build import build_model
from models.layout import Reduced
from workbench.sim.scenarios import resolve_driver
from workbench.sim.simulator import Simulator
from workbench.studies.load import load_study

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    study = load_study(ROOT / "studies" / "compare.yaml")
    run = next(
        r for r in study.runs if r.tuning_name == "stability_osqp" and "1.18" in r.scenario.name
    )
    car = build_model()
    tuning = TwoStageTuning.model_validate(run.tuning)
    driver = resolve_driver(car, run.scenario)
    trace = Simulator(car, study.study.simulation).run(driver, TwoStage(car, tuning)).trace
    trace = trace.iloc[:-1]
    states = trace[list(Reduced.names())].to_numpy()
    refs = [
        Reference(r.t, r.delta, r.decel_cmd, r.r_des, r.beta_ref, mu=r.mu_used)
        for r in trace.itertuples()
    ]
    print(f"replaying {len(states)} steps of {run.scenario.name} / two_stage stability")
    print(f"{'solver / api':24s} {'median':>8s} {'p99':>8s} {'max':>8s}  µs per step, fallbacks")
    pairs = [(s, api) for s in ("osqp", "clarabel") for api in ("qpsolvers", "direct")]
    for solver, api in [*pairs, ("qrqp", "direct")]:  # qrqp: the step Function, generated C
        controller = TwoStage(car, tuning.model_copy(update={"solver": solver, "api": api}))
        controller.reset(ControlContext(0.01))
        us = [
            controller.step(ref.t, z, ref).wall_time_ns / 1e3
            for z, ref in zip(states, refs, strict=True)
        ]
        a = np.asarray(us)
        print(f"{solver + ' / ' + api:24s} {np.median(a):8.1f} {np.percentile(a, 99):8.1f} "
              f"{a.max():8.1f}  {controller.fallbacks}")  # fmt: skip


if __name__ == "__main__":
    main()
