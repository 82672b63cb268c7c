"""Per-call cost of the shared model's Functions: CasADi VM from Python vs generated C.

Run: ``.venv/bin/python benchmarks/model_calls.py [--repeats N]``. Prints median (and p90) µs per
call for the full plant's right-hand side, its Jacobian in (x, u), the reduced model with its
quasi-static slip solve, and one 10 ms RK4 interval (ten 1 ms steps):

- ``python VM``: the SX Function called from Python with numpy arguments;
- ``python .so``: the same Function generated to C, compiled with ``gcc -O2``, loaded with
  ``casadi.external`` and called from Python (so still one Python call per evaluation);
- ``C loop``: the generated C called in a C loop, timed with ``clock_gettime`` (no Python).

Figures are measurements of this machine, not asserted anywhere.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from models.build import build_model
from models.integration import rk4_step
from models.layout import Reduced
from models.vehicle import free_rolling_state

C_LOOP = r"""
#include <stdio.h>
#include <time.h>
#include "{name}.h"
static double now(void) {{
  struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec;
}}
int main(void) {{
  static double in[64][64], out[8][4096], w[1 << 16];
  static casadi_int iw[1 << 12];
  const double *arg[64]; double *res[8];
  casadi_int n_in = {name}_n_in(), n_out = {name}_n_out(), k, i;
  double x[] = {{ {x} }};
  for (i = 0; i < n_in; ++i) arg[i] = in[i];
  for (i = 0; i < {nx}; ++i) in[0][i] = x[i];
  in[1][4] = 300.0; in[2][0] = 0.01; in[3][0] = 0.3;
  for (i = 0; i < n_out; ++i) res[i] = out[i];
  double times[{repeats}];
  for (k = 0; k < {repeats}; ++k) {{
    double t0 = now();
    for (i = 0; i < {inner}; ++i) {name}(arg, res, iw, w, 0);
    times[k] = (now() - t0) / {inner};
  }}
  for (k = 0; k < {repeats}; ++k) printf("%.6e\n", times[k]);
  return 0;
}}
"""


def _stats(seconds: np.ndarray) -> tuple[float, float]:
    us = np.asarray(seconds) * 1e6
    return float(np.median(us)), float(np.percentile(us, 90))


def time_python(f: ca.Function, args: list, repeats: int) -> tuple[float, float]:
    f(*args)
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        f(*args)
        samples.append((time.perf_counter_ns() - t0) * 1e-9)
    return _stats(np.array(samples))


def compile_function(f: ca.Function, folder: Path) -> Path:
    cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": True})
    cg.add(f)
    cg.generate(str(folder) + "/")
    so = folder / f"lib{f.name()}.so"
    subprocess.run(
        ["gcc", "-O2", "-shared", "-fPIC", "-o", str(so), str(folder / f"{f.name()}.c")],
        check=True,
    )
    return so


def time_c_loop(f: ca.Function, folder: Path, x0: np.ndarray, repeats: int) -> tuple[float, float]:
    name = f.name()
    source = folder / f"{name}_bench.c"
    inner = 2000
    source.write_text(
        C_LOOP.format(
            name=name,
            x=", ".join(f"{v:.17g}" for v in x0),
            nx=x0.size,
            repeats=repeats,
            inner=inner,
        )
    )
    exe = folder / f"{name}_bench"
    subprocess.run(
        ["gcc", "-O2", "-o", str(exe), str(source), str(folder / f"{name}.c"), "-lm"],
        check=True,
    )
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    return _stats(np.array([float(v) for v in out.split()]))


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000)
    args = parser.parse_args()

    car = build_model()
    plant = car.plant.dynamics
    x_sym = ca.SX.sym("x", plant.size1_in(0))
    u_sym = ca.SX.sym("u", 5)
    d_sym, mu_sym = ca.SX.sym("delta"), ca.SX.sym("mu")
    dx = plant(x_sym, u_sym, d_sym, mu_sym)
    jac = ca.Function(
        "vehicle_jacobian",
        [x_sym, u_sym, d_sym, mu_sym],
        [ca.jacobian(dx, ca.vertcat(x_sym, u_sym))],
    )
    step = rk4_step(plant, 1e-3, substeps=10)
    x0 = free_rolling_state(car.vehicle, 100 / 3.6)
    z0 = x0[: Reduced.size()]
    u0 = np.array([0.0, 0.0, 0.0, 0.0, 300.0])
    cases = [
        ("plant rhs", plant, x0),
        ("plant jacobian d(dx)/d(x,u)", jac, x0),
        ("reduced rhs + quasi-static slips", car.reduced.dynamics, z0),
        ("RK4 10 ms (10 x 1 ms)", step, x0),
    ]
    gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()
    print(f"CPU: {cpu_name()}, Python {platform.python_version()}")
    print(f"CasADi {ca.__version__}, {gcc[0] if gcc else 'gcc ?'}; median (p90) in µs per call")
    print(f"{'function':36s} {'nodes':>7s} {'python VM':>18s} {'python .so':>18s} {'C loop':>16s}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for label, f, x in cases:
            call_args = [x, u0, 0.01, 0.3]
            vm = time_python(f, call_args, args.repeats)
            so = compile_function(f, folder)
            ext = ca.external(f.name(), str(so))
            np.testing.assert_allclose(
                np.asarray(ext(*call_args)), np.asarray(f(*call_args)), rtol=1e-12, atol=1e-12
            )
            compiled = time_python(ext, call_args, args.repeats)
            c_loop = time_c_loop(f, folder, np.asarray(x, dtype=float), 50)
            print(
                f"{label:36s} {f.n_nodes():7d} {vm[0]:9.2f} ({vm[1]:6.2f}) "
                f"{compiled[0]:9.2f} ({compiled[1]:6.2f}) {c_loop[0]:8.3f} ({c_loop[1]:6.3f})"
            )


if __name__ == "__main__":
    main()
