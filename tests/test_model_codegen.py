"""The shared model generates to plain C that needs only libm and matches the CasADi VM."""

from __future__ import annotations

import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

from models.build import build_model
from models.layout import Reduced
from models.tyre import MagicFormulaTyre
from models.vehicle import free_rolling_state

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc"),
]

LIBM = {"atan", "cos", "sin", "sincos", "sqrt", "tanh", "pow", "fmax", "fmin", "exp", "fabs"}


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    car = build_model()
    functions = [
        car.plant.dynamics,
        car.plant.signals,
        car.reduced.dynamics,
        car.powertrain.efficiency,
        car.powertrain.battery,
        car.powertrain.regen_limit,
        MagicFormulaTyre(car.params.tyre).functions()["tyre_sdc"],
    ]
    folder = tmp_path_factory.mktemp("cg")
    cg = ca.CodeGenerator("model.c", {"with_header": True})
    for f in functions:
        cg.add(f)
    cg.generate(str(folder) + "/")
    so = folder / "libmodel.so"
    subprocess.run(
        [
            "gcc",
            "-std=c99",
            "-O2",
            "-Wall",
            "-Wextra",
            "-Wno-unused-parameter",
            "-Werror",
            "-shared",
            "-fPIC",
            "-o",
            str(so),
            str(folder / "model.c"),
            "-lm",
        ],
        check=True,
    )
    return car, functions, so


def test_generated_code_needs_only_libm(compiled):
    _, _, so = compiled
    symbols = subprocess.run(
        ["nm", "-D", "--undefined-only", str(so)], capture_output=True, text=True, check=True
    ).stdout
    names = {line.split()[-1].split("@")[0] for line in symbols.splitlines() if line.strip()}
    names -= {
        "__cxa_finalize",
        "_ITM_registerTMCloneTable",
        "_ITM_deregisterTMCloneTable",
        "__gmon_start__",
    }
    assert names <= LIBM, names - LIBM


def _samplers(car, rng):
    """A plausible random value for each argument name of the model's Functions."""
    x0 = free_rolling_state(car.vehicle, 25.0)
    x_spread = np.r_[1, 1, 1, 0.1, 1, 10, 10, 10, 10, 0, 0, 1]
    return {
        "x": lambda n: x0 + rng.normal(0, 0.05, n) * x_spread,
        "z": lambda n: x0[: Reduced.size()] + rng.normal(0, 0.05, n),
        "u": lambda n: rng.uniform(0, 400, n),
        "delta": lambda n: rng.uniform(-0.02, 0.02, n),
        "mu": lambda n: rng.uniform(0.1, 0.9, n),
        "kappa": lambda n: rng.normal(0, 0.05, n),
        "alpha": lambda n: rng.normal(0, 0.05, n),
        "Fz": lambda n: rng.uniform(1000, 6000, n),
        "omega": lambda n: rng.uniform(0, 130, n),
        "omega_m": lambda n: rng.uniform(0, 900, n),
        "T_m": lambda n: rng.uniform(0, 180, n),
        "P": lambda n: rng.uniform(-2e4, 6e4, n),
        "soc": lambda n: rng.uniform(0.1, 0.9, n),
    }


def test_generated_code_matches_the_vm(compiled):
    car, functions, so = compiled
    samplers = _samplers(car, np.random.default_rng(7))
    for f in functions:
        ext = ca.external(f.name(), str(so))
        for _ in range(20):
            args = [samplers[f.name_in(i)](f.size1_in(i)) for i in range(f.n_in())]
            for a, b in zip(f.call(args), ext.call(args), strict=True):
                np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-11, atol=1e-10)
