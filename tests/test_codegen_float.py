"""The C packages' single-precision builds (``make float``): they compute in float, replay the
double trace within the float tolerance on each result vector's scale, and count their
instructions exactly; DAQP's source in a package builds DAQP as the casadi wheel's library."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from controllers.nmpc.controller import FLOAT_TOLERANCE
from controllers.registry import CONTROLLERS
from models.compiled import casadi_dir
from workbench.deploy import codegen
from workbench.deploy.build_files import CFLAGS
from workbench.deploy.targets import generate
from workbench.sim.simulator import SimulationSettings

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        shutil.which("gcc") is None or shutil.which("make") is None, reason="needs gcc and make"
    ),
]

# the steps whose float build meets its float tolerance (each result vector's largest
# magnitude: 1e-4 by default, measured 2.9e-5 VSE, 9.4e-6 plant, 7.7e-8 brake ECU; the condensed
# NMPC's 2e-3, measured 6.3e-4, its multipliers and KKT residual not judged); the SDRE's and the
# two-stage's do not (docs/c_packages.md, "Single precision")
FLOAT_SAFE = {"vse": "default", "plant": "default", "brake_ecu": "default",
              "nmpc": "energy_rti_condensed"}  # fmt: skip


# the packages whose instructions these tests do not count, built at gcc -O0: the condensed
# NMPC's 8 MB of C take about 3 minutes per precision at the package's -O2 and 40 s at -O0, and
# without -ffast-math gcc reorders no floating-point operation at any level, so every result is
# the same (measured on energy_rti_condensed's package: the same float error, 6.3e-4)
UNCOUNTED = {"nmpc": CFLAGS.replace("-O2", "-O0") + " -I$(CASADI_DIR)/include"}


@pytest.fixture(scope="module")
def floats(car, tmp_path_factory):
    root = tmp_path_factory.mktemp("float_packages")
    built = {}
    for target, tuning in FLOAT_SAFE.items():
        out = root / target
        generate(car, target, tuning, out, SimulationSettings())
        with pytest.MonkeyPatch.context() as patch:
            if target in UNCOUNTED:  # make takes CFLAGS from the environment
                patch.setenv("CFLAGS", UNCOUNTED[target])
            codegen.build(out)
            codegen.build(out, codegen.FLOAT)
        built[target] = out
    return built


@pytest.mark.parametrize("target", FLOAT_SAFE)
def test_the_float_build_replays_the_double_trace_within_its_tolerance(floats, target):
    double = codegen.check(floats[target])
    single = codegen.check(floats[target], real=codegen.FLOAT)
    assert double["real"] == "double" and single["real"] == "float"
    tolerance = FLOAT_TOLERANCE if target == "nmpc" else 1e-4
    assert single["ok"] and single["max_rel_error"] <= tolerance, single
    # it computes in float: its error is far above double's and near float's resolution
    # (2^-24 = 6e-8 relative)
    assert single["max_rel_error"] > 1e3 * max(double["max_rel_error"], 1e-12)
    assert single["max_rel_error"] > 1e-8
    # its arguments and results take half the bytes, its work less (its pointers and integers
    # keep their size)
    assert 2 * single["bytes"]["in"] == double["bytes"]["in"]
    assert 2 * single["bytes"]["out"] == double["bytes"]["out"]
    assert single["bytes"]["work"] < double["bytes"]["work"]


def test_the_float_nmpc_falls_back_where_double_does_and_meets_its_kkt_test(floats):
    """The condensed NMPC in float takes double's decision on every sample of its trace (the
    fallback flag is a judged result: its error is 0), and its KKT residual, not judged against
    double's, stays below the step's tolerance wherever it accepts."""
    single = codegen.check(floats["nmpc"], real=codegen.FLOAT)
    errors = single["max_abs_error"]
    n_out = len(errors)
    fallback, residual = errors[n_out - 2], errors[n_out - 1]
    assert fallback == 0.0
    tolerance = CONTROLLERS["nmpc"].tuning().kkt_tolerance
    assert 1e-8 < residual < tolerance


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind counts the instructions")
def test_the_float_builds_instruction_counts_repeat_exactly(floats):
    first = codegen.instructions(floats["vse"], real=codegen.FLOAT)
    again = codegen.instructions(floats["vse"], real=codegen.FLOAT)
    assert first is not None and again is not None
    assert first["per_step"] == again["per_step"] and len(first["per_step"]) > 400


def test_daqp_from_the_packages_source_is_the_casadi_wheels_daqp(car, tmp_path):
    """A package whose step solves with DAQP carries DAQP 0.5.1's source for its float build;
    built in double from that source, the step replays bit for bit as with the casadi wheel's
    libdaqpstat.a (the two-stage step on daqp), and the float build links no casadi library."""
    spec = CONTROLLERS["two_stage"]
    tuning = spec.tuning(**spec.preset("stability").model_dump() | {"solver": "daqp"})
    out = tmp_path / "two_stage_daqp"
    generate(car, "two_stage", tuning, out, SimulationSettings())
    refusal = codegen.float_refusal(out)
    if refusal is not None:  # offline, no REGEN_DAQP_SOURCE: the package says so
        assert "DAQP's source is not in this package" in refusal
        failed = subprocess.run(["make", "-s", "-C", str(out), "float"], capture_output=True,
                                text=True)  # fmt: skip
        assert failed.returncode != 0 and "no single-precision build" in failed.stderr
        pytest.skip(refusal)
    sources = sorted((out / "daqp" / "src").glob("*.c"))
    assert {p.name for p in sources} >= {"daqp.c", "api.c", "factorization.c", "utils.c"}
    assert "MIT License" in (out / "daqp" / "LICENSE").read_text()
    flags = ["-std=c99", "-O2", f"-I{casadi_dir() / 'include'}"]
    objects = []
    package = [out / "two_stage_step.c", out / "regen_two_stage.c", out / "harness.c"]
    for source in [*sources, *package]:
        objects.append(tmp_path / f"{source.stem}.o")
        subprocess.run(["gcc", *flags, f"-I{out / 'daqp' / 'include'}", "-c", str(source), "-o",
                        str(objects[-1])], check=True, capture_output=True)  # fmt: skip
    subprocess.run(["gcc", "-o", str(out / "harness"), *map(str, objects), "-lm"], check=True,
                   capture_output=True)  # fmt: skip
    report = codegen.check(out)
    assert report["ok"] and report["max_rel_error"] == 0.0 and report["steps"] > 400
    codegen.build(out, codegen.FLOAT)
    linked = subprocess.run(["ldd", str(out / "harness_float")], capture_output=True, text=True)
    assert "casadi" not in linked.stdout
