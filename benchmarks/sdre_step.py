"""The SDRE step split: the SDC evaluation vs the Riccati solve, by ARE solver (each solver's
whole step is in ``workbench bench``).

Run: ``.venv/bin/python benchmarks/sdre_step.py``. Records the states of one paper run
(scenario 2, tuning Q2), then replays them through fresh controllers: the paper's warm-started
Newton-Kleinman, SciPy's ``solve_continuous_are`` and python-control's ``care`` (SLICOT).
Prints median / p99 / max µs per part. Figures are measurements, not asserted anywhere.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from controllers.base import ControlContext, Reference
from controllers.riccati import solve_are
from controllers.sdre import SDRE, SDRETuning
from models.build import build_model
from models.layout import Reduced
from workbench.sim.scenarios import resolve_driver
from workbench.sim.simulator import Simulator
from workbench.studies.load import load_study

ROOT = Path(__file__).resolve().parents[1]


def stats(us: list[float]) -> str:
    a = np.asarray(us)
    return f"{np.median(a):8.1f} {np.percentile(a, 99):8.1f} {a.max():8.1f}"


def main() -> None:
    study = load_study(ROOT / "studies" / "paper.yaml")
    run = next(r for r in study.runs if r.tuning_name == "Q2" and "1.18" in r.scenario.name)
    car = build_model()
    tuning = SDRETuning.model_validate(run.tuning)
    result = Simulator(car, study.study.simulation).run(
        resolve_driver(car, run.scenario), SDRE(car, tuning)
    )
    tr = result.trace.iloc[:-1]
    states = tr[list(Reduced.names())].to_numpy()
    refs = [
        Reference(row.t, row.delta, row.decel_cmd, row.r_des, row.beta_ref, mu=row.mu_used)
        for row in tr.itertuples()
    ]
    print(f"replaying {len(states)} steps of {run.scenario.name} / sdre Q2")
    print(f"{'':34s} {'median':>8s} {'p99':>8s} {'max':>8s}  µs")
    for solver in ("kleinman", "scipy", "care"):
        controller = SDRE(car, tuning.model_copy(update={"riccati_solver": solver}))
        controller.reset(ControlContext(0.01))
        sdc_us, are_us = [], []
        for z, ref in zip(states, refs, strict=True):
            t0 = time.perf_counter_ns()
            pt = controller.operating_point(z, ref)
            sdc_us.append((time.perf_counter_ns() - t0) / 1e3)
            t0 = time.perf_counter_ns()
            solve_are(solver, pt["A"], pt["B"], pt["Q"], np.diag(pt["r"].ravel()), controller.P,
                      tuning.kleinman_iterations)  # fmt: skip
            are_us.append((time.perf_counter_ns() - t0) / 1e3)
            controller.step(ref.t, z, ref)  # the next sample's warm start
        if solver == "kleinman":
            print(f"{'SDC + penalties (CasADi call)':34s} {stats(sdc_us)}")
        print(f"{'ARE, ' + solver:34s} {stats(are_us)}")


if __name__ == "__main__":
    main()
