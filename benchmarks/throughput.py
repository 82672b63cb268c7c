"""Study throughput: runs per minute with 1 and 2 local workers and a 2-worker Dask LocalCluster.

Run: ``.venv/bin/python benchmarks/throughput.py``. The sweep: the paper's turn on mu 0.3 at
six decelerations (0.3-1.8 m/s^2) x SDRE Q1, Q2, two-stage and phased_regen, 10 s each (24
runs), every executor into a fresh folder (finished runs would be skipped otherwise). Worker
start-up and model builds are included; figures are measurements, not asserted.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from workbench.studies.load import load_study
from workbench.studies.runner import run_all

STUDY = """\
name: throughput
scenarios:
  - name: turn
    steering: {t_start: 1.0, ramp_s: 1.0, lateral_accel_fraction: 0.6}
    braking: {t_start: 4.0, ramp_s: 0.5, decel: 1.0}
    duration: 10.0
controllers:
  - name: phased_regen
  - name: sdre
    tunings: {Q1: {Q: [1.0, 0.0, 0.0, 0.0, 0.0]}, Q2: {Q: [1.0, 0.01, 0.01, 0.001, 0.0]}}
  - name: two_stage
sweep:
  axes: {scenario.braking.decel: {linspace: [0.3, 1.8, 6]}}
"""


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "throughput.yaml"
        path.write_text(STUDY)
        runs = load_study(path).runs
        rates = {}
        for label, jobs, executor in (("local, 1 worker", 1, "local"),
                                      ("local, 2 workers", 2, "local"),
                                      ("dask LocalCluster, 2 workers", 2, "dask")):  # fmt: skip
            start = time.perf_counter()
            summary = run_all(runs, Path(tmp) / label.replace(" ", "_"), jobs, executor=executor)
            wall = time.perf_counter() - start
            rates[label] = 60.0 * len(runs) / wall
            ok = int((summary.status == "ok").sum())
            print(f"{label:30s} {len(runs)} runs ({ok} ok) in {wall:6.1f} s: "
                  f"{rates[label]:6.1f} runs/min")  # fmt: skip
        base = rates["local, 1 worker"]
        print(
            f"scaling vs 1 worker: local x2 {rates['local, 2 workers'] / base:.2f}, "
            f"dask x2 {rates['dask LocalCluster, 2 workers'] / base:.2f}"
        )


if __name__ == "__main__":
    main()
