"""C packages: they build with the strict flags, replay the Python trace within tolerance,
allocate nothing, regenerate as a no-op, and the harness catches a wrong result."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from workbench.deploy import codegen
from workbench.deploy.targets import generate
from workbench.sim.simulator import SimulationSettings

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        shutil.which("gcc") is None or shutil.which("make") is None, reason="needs gcc and make"
    ),
]

# what the step's object code may call: libm, and the string.h copies (memcpy, memmove, memset)
ALLOWED = {
    "sqrt",
    "atan",
    "atan2",
    "tan",
    "tanh",
    "sin",
    "cos",
    "sincos",
    "exp",
    "pow",
    "fmax",
    "fmin",
}
ALLOWED |= {"fabs", "log", "memcpy", "memmove", "memset"}


@pytest.fixture(scope="module")
def packages(car, tmp_path_factory):
    root = tmp_path_factory.mktemp("packages")
    built = {}
    targets = (("sdre", "Q2"), ("two_stage", "stability"), ("nmpc", "energy_rti"),
               ("vse", "default"), ("plant", "default"), ("brake_ecu", "default"))  # fmt: skip
    for target, tuning in targets:
        out = root / target
        result = generate(car, target, tuning, out, SimulationSettings())
        assert result.written and result.steps > 400
        codegen.build(out)
        built[target] = out
    return built


# the SDRE, VSE, plant and brake-ECU C is the Python's code: 1e-9; the two-stage C (qrqp) is
# held to the Python controller on OSQP: 1e-5, the two solvers' agreement; the NMPC's QP by
# qrqp in C and in CasADi's virtual machine: 1e-6
TOLERANCES = [("sdre", 1e-9), ("two_stage", 1e-5), ("nmpc", 1e-6), ("vse", 1e-9),
              ("plant", 1e-9), ("brake_ecu", 1e-9)]  # fmt: skip


@pytest.mark.parametrize(("target", "tolerance"), TOLERANCES)
def test_package_replays_the_python_trace_within_tolerance(packages, target, tolerance):
    out = packages[target]
    flags = (out / "Makefile").read_text()
    assert "-std=c99 -Wall -Wextra -Werror -O2" in flags
    report = codegen.check(out)
    assert report["ok"], report
    assert report["max_rel_error"] <= tolerance
    assert report["steps"] > 400


@pytest.mark.parametrize("target", ["sdre", "two_stage", "nmpc", "vse", "plant", "brake_ecu"])
def test_step_calls_nothing_but_libm(packages, target):
    library = packages[target] / f"libregen_{target}.a"
    symbols = subprocess.run(["nm", str(library)], capture_output=True, text=True, check=True)
    rows = [line.split() for line in symbols.stdout.splitlines() if len(line.split()) >= 2]
    undefined = {r[-1] for r in rows if r[-2] == "U"}
    defined = {r[-1] for r in rows if r[-2] != "U"}
    external = undefined - defined
    assert external <= ALLOWED, external - ALLOWED  # in particular no malloc / free


# a counting allocator linked into the harness (GNU ld's --wrap): malloc, calloc, realloc and
# free, and the package's step, wrapped; the calls made while a step runs are counted
COUNTING = """#include <stdio.h>
#include <stdlib.h>
#include "regen_{t}.h"
void* __real_malloc(size_t n);
void* __real_calloc(size_t n, size_t size);
void* __real_realloc(void* p, size_t n);
void __real_free(void* p);
int __real_regen_{t}_step(const regen_{t}_in* in, regen_{t}_out* out, regen_{t}_work* work);
static int inside = 0;
static long calls = 0, steps = 0;
void* __wrap_malloc(size_t n) {{ calls += inside; return __real_malloc(n); }}
void* __wrap_calloc(size_t n, size_t size) {{ calls += inside; return __real_calloc(n, size); }}
void* __wrap_realloc(void* p, size_t n) {{ calls += inside; return __real_realloc(p, n); }}
void __wrap_free(void* p) {{ calls += inside; __real_free(p); }}
int __wrap_regen_{t}_step(const regen_{t}_in* in, regen_{t}_out* out, regen_{t}_work* work) {{
  int status;
  inside = 1;
  status = __real_regen_{t}_step(in, out, work);
  inside = 0;
  ++steps;
  return status;
}}
__attribute__((destructor)) static void report(void) {{
  fprintf(stderr, "counted: %ld steps, %ld allocator calls inside them\\n", steps, calls);
}}
"""
COUNTED = """counted: harness.o libregen_{t}.a counting.o
\t$(CC) $(CFLAGS) -o $@ harness.o counting.o libregen_{t}.a $(LDLIBS) \\
\t  -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=free,--wrap=regen_{t}_step
counting.o: counting.c
\t$(CC) -std=gnu99 -Wall -Wextra -Werror -O2 -c $< -o $@
"""


def allocations_inside_steps(out, target: str) -> tuple[int, int]:
    """The steps a replay of the package at ``out`` ran and the allocator calls (malloc, calloc,
    realloc, free) made inside them, counted by an allocator interposed on its harness."""
    (out / "counting.c").write_text(COUNTING.format(t=target))
    (out / "counted.mk").write_text(COUNTED.format(t=target))
    subprocess.run(["make", "-C", str(out), "-f", "Makefile", "-f", "counted.mk", "counted"],
                   check=True, capture_output=True)  # fmt: skip
    run = subprocess.run([str(out / "counted"), str(out / "trace.bin")], cwd=out,
                         capture_output=True, text=True, check=True)  # fmt: skip
    steps, calls = (int(v) for v in re.findall(r"counted: (\d+) steps, (\d+)", run.stderr)[0])
    return steps, calls


@pytest.mark.parametrize("target", ["sdre", "two_stage", "nmpc", "vse", "plant", "brake_ecu"])
def test_no_step_allocates(packages, target):
    steps, calls = allocations_inside_steps(packages[target], target)
    assert steps > 400 and calls == 0


def test_harness_fails_on_a_wrong_result(packages, tmp_path):
    source = packages["sdre"]
    copy = tmp_path / "pkg"
    shutil.copytree(source, copy)
    data = np.fromfile(copy / "trace.bin", dtype="<f8")
    steps, n_in, n_out = (int(v) for v in data[:3])
    rows = data[3:].reshape(steps, n_in + n_out)
    rows[steps // 2, n_in] *= 1 + 1e-6  # one torque of one sample, 1e-6 off
    np.concatenate([data[:3], rows.ravel()]).tofile(copy / "trace.bin")
    report = codegen.check(copy)
    assert not report["ok"]
    assert report["max_rel_error"] == pytest.approx(1e-6, rel=1e-3)


def test_regenerating_is_a_no_op_and_a_new_tuning_is_not(car, packages):
    out = packages["sdre"]
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    again = generate(car, "sdre", "Q2", out, SimulationSettings())
    assert not again.written
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before
    fingerprint = json.loads((out / "manifest.json").read_text())["fingerprint"]
    other = generate(car, "sdre", "Q1", out.parent / "sdre_q1", SimulationSettings())
    assert other.written
    assert json.loads((other.out / "manifest.json").read_text())["fingerprint"] != fingerprint


@pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake")
def test_cmake_build_and_ctest(packages, tmp_path):
    build = tmp_path / "build"
    source = packages["plant"]
    subprocess.run(["cmake", "-S", str(source), "-B", str(build)], check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True)
    subprocess.run(["ctest", "--test-dir", str(build)], check=True, capture_output=True)


def test_harness_times_each_samples_fastest_replay_and_names_the_slowest(packages):
    report = codegen.check(packages["sdre"], repeats=3)
    assert report["repeats"] == 3
    fastest, every = report["us_min"], report["us"]
    # each sample's fastest replay is at most any of its replays: so are their order statistics
    assert fastest["median"] <= every["median"] and fastest["max"] <= every["max"]
    worst = report["worst"]
    samples = [k for k, _ in worst]
    assert len(set(samples)) == 5 and all(0 <= k < report["steps"] for k in samples)
    times = [us for _, us in worst]
    assert times == sorted(times, reverse=True) and times[0] == pytest.approx(fastest["max"])


def _nmpc_package(car, out, preset="energy_rti", **update):
    from controllers.registry import CONTROLLERS

    spec = CONTROLLERS["nmpc"]
    tuning = spec.tuning(**spec.preset(preset).model_dump() | update)
    generate(car, "nmpc", tuning, out, SimulationSettings())
    codegen.build(out)
    return codegen.check(out)


def test_a_budgeted_qp_falls_back_alike_in_python_and_c(car, tmp_path):
    """The whole QP by qrqp: with a budget of one active-set iteration many samples fall back;
    the C step goes on past the QP's failure flag (CasADi's generated caller would return on
    it) and reproduces every result of the Python step, the fallback flag and the shifted plan
    included."""
    report = _nmpc_package(car, tmp_path / "budget", qp_max_iter=1)
    assert report["ok"], report
    assert report["max_rel_error"] <= 1e-6
    fallback = np.fromfile(tmp_path / "budget" / "trace.bin", dtype="<f8")
    steps, n_in, n_out = (int(v) for v in fallback[:3])
    flags = fallback[3:].reshape(steps, n_in + n_out)[:, n_in + n_out - 2]  # fallback, kkt
    assert 0 < int((flags > 0.5).sum()) < steps
    assert "flag is judged by the step" in (tmp_path / "budget" / "nmpc_rti_step.c").read_text()


def test_the_hpipm_route_replays_and_links_the_casadi_wheels_hpipm(car, tmp_path):
    """The Riccati interior-point route: its package links libhpipm and libblasfeo from the
    installed casadi and replays the Python trace to 1e-6; beyond libm its step calls only
    HPIPM, BLASFEO and (CasADi's HPIPM glue, per solve) malloc and free."""
    out = tmp_path / "hpipm"
    report = _nmpc_package(car, out, qp_solver="hpipm")  # the whole QP, in stage order
    assert report["ok"], report
    assert report["max_rel_error"] <= 1e-6 and report["steps"] > 400
    assert "-lhpipm -lblasfeo" in (out / "Makefile").read_text()
    solver, rest = _external_symbols(out, ("d_ocp_qp", "blasfeo_"))
    assert solver and rest <= ALLOWED | {"malloc", "free"}


# DAQP's functions a step calls: the solve, and its setup on the static workspace
DAQP = ("daqp", "activate_constraints", "update_ldp")


def _external_symbols(out, prefixes, target="nmpc") -> tuple[set[str], set[str]]:
    """The symbols the package's library needs from elsewhere: the solver's (``prefixes``),
    and the rest."""
    symbols = subprocess.run(["nm", str(out / f"libregen_{target}.a")], capture_output=True,
                             text=True, check=True)  # fmt: skip
    rows = [line.split() for line in symbols.stdout.splitlines() if len(line.split()) >= 2]
    external = {r[-1] for r in rows if r[-2] == "U"} - {r[-1] for r in rows if r[-2] != "U"}
    solver = {name for name in external if any(p in name for p in prefixes)}
    return solver, external - solver


def test_the_condensed_daqp_route_replays_and_links_the_casadi_wheels_daqp(car, tmp_path):
    """energy_rti_condensed's package (the QP condensed onto the motor torque, slips and slacks,
    move blocked, by DAQP) replays the Python trace (the Python controller runs the same compiled C)
    to 1e-6, links the casadi wheel's static libdaqpstat, warm starts DAQP from the previous
    multipliers and goes on past a DAQP failure flag (its solver has memory: a checked-out call,
    then the flag); beyond libm its step calls only DAQP, allocates nothing, and its first sample
    costs at most three warm ones (counted by callgrind where installed)."""
    out = tmp_path / "daqp"
    report = _nmpc_package(car, out, "energy_rti_condensed")
    assert report["ok"], report
    assert report["max_rel_error"] <= 1e-6 and report["steps"] > 400
    assert "-ldaqpstat" in (out / "Makefile").read_text()
    source = (out / "nmpc_rti_step.c").read_text()
    assert "(void)flag; /* nmpc_qp_ldp: its flag is judged by the step */" in source
    assert "DAQP's first working set, the initial multipliers'" in source
    solver, rest = _external_symbols(out, DAQP)
    assert solver and rest <= ALLOWED
    # DAQP's workspace in static memory: set up in place, never allocated nor freed
    assert not solver & {"setup_daqp", "free_daqp_workspace", "free_daqp_ldp"}, solver
    steps, calls = allocations_inside_steps(out, "nmpc")
    assert steps > 400 and calls == 0
    if shutil.which("valgrind") is not None:
        # the cold start within 3 warm samples (the whole QP's by qrqp: 764 M against 12 M)
        per_step = np.array(codegen.instructions(out)["per_step"])
        assert per_step[0] <= 3 * np.median(per_step[1:]), (per_step[0], np.median(per_step))


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind counts the instructions")
def test_the_instruction_count_per_step_sums_to_the_whole_replays_and_repeats_exactly(
    packages, tmp_path
):
    """The bench's per-step counts (one callgrind dump after each step) against one count of
    the whole replay inside the step function (no dumps), and the same trace replayed twice:
    the second pass counts every step as the first did (instructions, unlike µs, do not depend
    on what else the machine runs)."""
    out = packages["sdre"]
    steps = json.loads((out / "manifest.json").read_text())["meta"]["trace"]
    counted = codegen.instructions(out, repeats=2)
    per_step = np.array(counted["per_step"])
    n = int(steps.split(", ")[1].split()[0])
    assert per_step.size == 2 * n
    np.testing.assert_array_equal(per_step[:n], per_step[n:])
    whole = tmp_path / "whole.out"
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={whole}",
                    "--toggle-collect=regen_sdre_step", str(out / "harness"),
                    str(out / "trace.bin"), "2"], capture_output=True, check=True,
                   env=os.environ | {"LD_BIND_NOW": "1"})  # fmt: skip
    total = next(int(line.split()[1]) for line in whole.read_text().splitlines()
                 if line.startswith("totals:"))  # fmt: skip
    assert total == per_step.sum()
    assert 2e4 < counted["mean"] < 2e5  # the SDRE step: tens of thousands (63 k measured)


def test_the_two_stage_daqp_route_replays_to_the_bit_and_links_the_casadi_wheels_daqp(
    car, tmp_path
):
    """With solver daqp both allocation QPs are DAQP's inside the step; the Python controller
    runs the package's compiled C, so the replay agrees to 1e-9; beyond libm the step calls
    only DAQP."""
    from controllers.registry import CONTROLLERS

    spec = CONTROLLERS["two_stage"]
    tuning = spec.tuning(**spec.preset("stability").model_dump() | {"solver": "daqp"})
    out = tmp_path / "two_stage_daqp"
    generate(car, "two_stage", tuning, out, SimulationSettings())
    codegen.build(out)
    report = codegen.check(out)
    assert report["ok"], report
    assert report["max_rel_error"] <= 1e-9 and report["steps"] > 400
    assert "-ldaqpstat" in (out / "Makefile").read_text()
    solver, rest = _external_symbols(out, DAQP, "two_stage")
    assert solver and rest <= ALLOWED
    assert not solver & {"setup_daqp", "free_daqp_workspace", "free_daqp_ldp"}, solver
    steps, calls = allocations_inside_steps(out, "two_stage")
    assert steps > 400 and calls == 0
