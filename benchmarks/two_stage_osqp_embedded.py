"""Two-stage step in C with OSQP's embedded code generation, beside the qrqp package (issue 7).

Run: ``.venv/bin/python benchmarks/two_stage_osqp_embedded.py``. Records the paper's scenario 2
with the two-stage controller on OSQP (stability tuning), then builds one C program from
CasADi's generated ``two_stage_demand`` (LQR schedule and wheel limits) and OSQP's embedded
code (vectors mode) of the tracking and regeneration QPs, set up exactly as the Python
controller's persistent solvers; it replays the recorded steps and prints µs per step (median /
p99 / max) and the largest torque difference to the Python controller. The qrqp package
(``workbench codegen two_stage``) is timed on the same steps. Figures are measured, not asserted.
"""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np
import osqp
import scipy.sparse as sp

from controllers.allocation import BIG, Demand
from controllers.two_stage import TwoStage, TwoStageTuning
from models.build import build_model
from models.layout import Input
from workbench.deploy import codegen
from workbench.deploy.codegen import GENERATED_PRAGMA
from workbench.deploy.targets import generate, paper_scenario_2
from workbench.sim.scenarios import resolve_driver
from workbench.sim.simulator import SimulationSettings, Simulator
from workbench.studies.worker import native_stdout_silenced

SETTINGS = {"eps_abs": 1e-9, "eps_rel": 1e-9, "warm_starting": True, "max_iter": 20000}

MAIN = r"""
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "osqp.h"
#include "trk_workspace.h"
#include "rgn_workspace.h"
#include "two_stage_demand.h"

static const double D[2][5] = {D_ROWS};
static double now_us(void) {
    struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec * 1e6 + t.tv_nsec * 1e-3;
}
static int by_value(const void* a, const void* b) {
    double x = *(const double*)a, y = *(const double*)b; return (x > y) - (x < y);
}
int main(int argc, char** argv) {
    FILE* f = fopen(argv[1], "rb"); double head[2];
    if (!f || fread(head, sizeof(double), 2, f) != 2) return 2;
    long n = (long)head[0], width = (long)head[1];
    double* data = malloc(sizeof(double) * n * width); double* times = malloc(sizeof(double) * n);
    if (fread(data, sizeof(double) * width, n, f) != (size_t)n) return 2;
    double F, Mz, limit, cap[4], q1[5], l1[9], u1[9], l2[11], u2[11], worst = 0.0;
    const double* arg[8]; double* res[4] = {&F, &Mz, &limit, cap};
    static double w[4096]; casadi_int iw[64];
    for (long k = 0; k < n; ++k) {
        const double* row = data + k * width;
        double start = now_us();
        arg[0] = row; arg[1] = row + 5; for (int i = 0; i < 6; ++i) arg[2 + i] = row + 10 + i;
        two_stage_demand(arg, res, iw, w, 0);
        for (int i = 0; i < 5; ++i) q1[i] = -2.0 * (W_F * D[0][i] * F + W_M * D[1][i] * Mz);
        for (int i = 0; i < 5; ++i) { l1[i] = 0.0; u1[i] = i < 4 ? BIG : fmax(limit, 0.0); }
        for (int i = 0; i < 4; ++i) { l1[5 + i] = -BIG; u1[5 + i] = fmax(cap[i], 0.0); }
        osqp_update_data_vec(&trk_solver, q1, l1, u1);
        osqp_solve(&trk_solver);
        const double* x1 = trk_solver.solution->x;
        for (int i = 0; i < 9; ++i) { l2[i] = l1[i]; u2[i] = u1[i]; }
        for (int j = 0; j < 2; ++j) {
            double a = 0.0; for (int i = 0; i < 5; ++i) a += D[j][i] * x1[i];
            l2[9 + j] = a; u2[9 + j] = a;
        }
        osqp_update_data_vec(&rgn_solver, NULL, l2, u2);
        osqp_solve(&rgn_solver);
        const double* x2 = rgn_solver.solution->x;
        times[k] = now_us() - start;
        for (int i = 0; i < 5; ++i) {
            double e = fabs(fmax(x2[i], 0.0) * 1000.0 - row[16 + i]); if (e > worst) worst = e;
        }
    }
    qsort(times, n, sizeof(double), by_value);
    printf("{\"steps\": %ld, \"max_abs_error_Nm\": %.3e, ", n, worst);
    printf("\"us\": {\"median\": %.3f, \"p99\": %.3f, \"max\": %.3f}}\n",
           times[n / 2], times[(long)(0.99 * (n - 1))], times[n - 1]);
    return 0;
}
"""


def main() -> None:
    car = build_model()
    tuning = TwoStageTuning(Q_beta=10.0, Q_r=100.0, w_M=10.0, solver="osqp")
    controller = TwoStage(car, tuning)
    simulator = Simulator(car, SimulationSettings())
    driver = resolve_driver(car, paper_scenario_2())
    with native_stdout_silenced():
        trace = codegen.record(controller, lambda c: simulator.run(driver, c))
    data = np.hstack([trace.args, trace.results[:, : Input.size()]])  # arguments, torques
    allocator = controller.allocator
    demand = Demand(1.0, 0.1, 0.5, np.full(4, 0.5))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for prefix, qp in (("trk_", allocator.tracking_qp(demand)),
                           ("rgn_", allocator.regen_qp(demand, np.array([1.0, 0.1])))):  # fmt: skip
            solver = osqp.OSQP()  # as controllers.allocation.PersistentOSQP, without polishing
            solver.setup(sp.csc_matrix(np.triu(qp.P)), qp.q, sp.csc_matrix(qp.A), qp.lower,
                         qp.upper, verbose=False, **SETTINGS)  # fmt: skip
            solver.codegen(str(folder), parameters="vectors", prefix=prefix, force_rewrite=True)
        generator = ca.CodeGenerator("two_stage_demand.c", {"with_header": True})
        generator.add(controller.law.demand)
        generator.generate(str(folder) + "/")
        source = folder / "two_stage_demand.c"
        source.write_text(GENERATED_PRAGMA + source.read_text())
        D = allocator.D
        main_c = MAIN.replace("D_ROWS", ", ".join("{" + ", ".join(f"{v:.17g}" for v in r) + "}"
                                                   for r in D))  # fmt: skip
        main_c = main_c.replace("W_F", repr(tuning.w_F)).replace("W_M", repr(tuning.w_M))
        main_c = main_c.replace("BIG", repr(BIG))
        (folder / "main.c").write_text(main_c)
        sources = [*sorted((folder / "src").glob("*.c")), folder / "trk_workspace.c",
                   folder / "rgn_workspace.c", source, folder / "main.c"]  # fmt: skip
        includes = [
            f"-I{d}" for d in (folder, folder / "inc" / "public", folder / "inc" / "private")
        ]
        subprocess.run(["gcc", "-std=c99", "-O2", *includes, "-o", str(folder / "run"),
                        *map(str, sources), "-lm"], check=True)  # fmt: skip
        replay = folder / "trace.bin"
        np.concatenate([[len(data), data.shape[1]], data.ravel()]).astype("<f8").tofile(replay)
        out = subprocess.run([str(folder / "run"), str(replay)], capture_output=True, text=True)
        package = folder / "qrqp"
        with native_stdout_silenced():
            generate(car, "two_stage", tuning, package, SimulationSettings(), paper_scenario_2())
        codegen.build(package)
        print("OSQP embedded (vectors) + CasADi demand, C:", out.stdout.strip() or out.stderr)
        print("qrqp package (workbench codegen two_stage), C:", codegen.check(package, 20))


if __name__ == "__main__":
    main()
