"""The closed loop's own cost per sample, beside the reference core of issue 24.

Run: ``.venv/bin/python benchmarks/loop_overhead.py [--repeats N] [--profile]``. Prints:

- the reference loop (``s = 0; for i in range(10**7): s += i`` in this CPython), whose time on a
  reference core is 0.5 s: the host's speed, measured beside the rest;
- a friction-only 20-s run of the paper's scenario 2 at 100 Hz (the sensors, the information
  chain, the supervisor, the plant's compiled interval, the logging), its fastest of the
  repeats, per sample, and scaled to the reference core (the target: 0.1 s);
- one call of the plant's compiled interval through CasADi's Python call and through
  :class:`models.compiled.Native` (ctypes), and the supervisor's;
- with ``--profile``, cProfile's top entries of one run.

Figures are measurements of this machine, not asserted anywhere.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

import numpy as np

from controllers.registry import CONTROLLERS
from controllers.supervisor import Supervisor
from models.build import build_model
from models.compiled import compiled
from models.parameters import load_params
from workbench.deploy.targets import paper_scenario_2
from workbench.sim.closed_loop import interval_function
from workbench.sim.scenarios import resolve_driver, road_vector
from workbench.sim.simulator import SimulationSettings, Simulator


def reference_loop_s() -> float:
    """The reference loop's time here [s] (0.5 s on the reference core), run as typed at a
    prompt: its names global (a function's locals run it about 2.5x faster)."""
    start = time.perf_counter()
    exec("s = 0\nfor i in range(10**7): s += i", {})
    return time.perf_counter() - start


def per_call_us(f, args, calls: int = 1000) -> float:
    """Mean µs per call of ``f(*args)``, after one warm-up call."""
    f(*args)
    start = time.perf_counter()
    for _ in range(calls):
        f(*args)
    return (time.perf_counter() - start) / calls * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--profile", action="store_true")
    opts = parser.parse_args()
    car = build_model(load_params())
    settings = SimulationSettings()
    simulator = Simulator(car, settings)
    driver = resolve_driver(car, paper_scenario_2())
    spec = CONTROLLERS["friction_only"]
    controller = spec.build(car, spec.tuning())
    simulator.run(driver, controller)  # compiles and warms
    reference = reference_loop_s()
    runs = []
    for _ in range(opts.repeats):
        start = time.perf_counter()
        result = simulator.run(driver, controller)
        runs.append(time.perf_counter() - start)
    samples = len(result.trace) - 1
    best = min(runs)
    print(f"reference loop: {reference:.2f} s here (0.5 s on the reference core)")
    print(f"friction-only 20-s run: {best:.3f} s, {best / samples * 1e6:.0f} µs per sample "
          f"(fastest of {opts.repeats}); on the reference core {best * 0.5 / reference:.3f} s "
          f"(target 0.1 s)")  # fmt: skip
    s = simulator.initial_state(driver)
    args = [s, np.array([100.0, 100.0, 100.0, 100.0, 200.0]), 0.01, road_vector(driver.scenario),
            settings.actuator_tau_s, 0.0]  # fmt: skip
    interval = interval_function(car, settings.sample_time, settings.plant_step_s)
    print(f"plant interval: CasADi call {per_call_us(compiled(interval), args):.1f} µs, native "
          f"{per_call_us(simulator.loop.interval, args):.1f} µs")  # fmt: skip
    supervisor = Supervisor(car)
    print(f"supervisor: native {per_call_us(supervisor._signals, (27.0, 0.01, 0.3, 0.9)):.1f} µs")
    if opts.profile:
        profile = cProfile.Profile()
        profile.runcall(simulator.run, driver, controller)
        pstats.Stats(profile).sort_stats("tottime").print_stats(12)


if __name__ == "__main__":
    main()
