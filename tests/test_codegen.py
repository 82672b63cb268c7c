"""C packages: they build with the strict flags, replay the Python trace within tolerance,
allocate nothing, regenerate as a no-op, and the harness catches a wrong result."""

from __future__ import annotations

import json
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
               ("vse", "default"), ("plant", "default"))  # fmt: skip
    for target, tuning in targets:
        out = root / target
        result = generate(car, target, tuning, out, SimulationSettings())
        assert result.written and result.steps > 400
        codegen.build(out)
        built[target] = out
    return built


# the SDRE, VSE and plant C is the Python's code: 1e-9; the two-stage C (qrqp) is held to the
# Python controller on OSQP: 1e-5, the two solvers' agreement; the NMPC's QP by qrqp in C and
# in CasADi's virtual machine: 1e-6
@pytest.mark.parametrize(("target", "tolerance"), [("sdre", 1e-9), ("two_stage", 1e-5),
                                                   ("nmpc", 1e-6), ("vse", 1e-9),
                                                   ("plant", 1e-9)])  # fmt: skip
def test_package_replays_the_python_trace_within_tolerance(packages, target, tolerance):
    out = packages[target]
    flags = (out / "Makefile").read_text()
    assert "-std=c99 -Wall -Wextra -Werror -O2" in flags
    report = codegen.check(out)
    assert report["ok"], report
    assert report["max_rel_error"] <= tolerance
    assert report["steps"] > 400


@pytest.mark.parametrize("target", ["sdre", "two_stage", "nmpc", "vse", "plant"])
def test_step_calls_nothing_but_libm(packages, target):
    library = packages[target] / f"libregen_{target}.a"
    symbols = subprocess.run(["nm", str(library)], capture_output=True, text=True, check=True)
    rows = [line.split() for line in symbols.stdout.splitlines() if len(line.split()) >= 2]
    undefined = {r[-1] for r in rows if r[-2] == "U"}
    defined = {r[-1] for r in rows if r[-2] != "U"}
    external = undefined - defined
    assert external <= ALLOWED, external - ALLOWED  # in particular no malloc / free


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


def test_a_qp_budget_is_refused_with_its_reason(car, tmp_path):
    from controllers.registry import CONTROLLERS
    from workbench.deploy.targets import DeployError

    tuning = CONTROLLERS["nmpc"].preset("energy_rti").model_copy(update={"qp_max_iter": 5})
    with pytest.raises(DeployError, match="qp_max_iter"):
        generate(car, "nmpc", tuning, tmp_path / "nmpc_budget", SimulationSettings())
    assert not (tmp_path / "nmpc_budget").exists()
