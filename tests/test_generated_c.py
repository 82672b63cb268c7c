"""The fixes to CasADi's generated C (models.generated_c): DAQP warm started from the initial
multipliers and with an iteration limit, compiled as the Python controller loads it, solve the
same QPs as CasADi's own DAQP plugin; a warm start that is wrong is left, not trusted."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from models.compiled import compiled
from models.generated_c import patched

RNG = np.random.default_rng(7)
N_X, N_A = 12, 18


def _qp() -> dict[str, np.ndarray]:
    """A strictly convex QP with some of its bounds and rows active at the optimum."""
    M = RNG.normal(size=(N_X, N_X))
    return {
        "h": M @ M.T + N_X * np.eye(N_X),
        "g": 10 * RNG.normal(size=N_X),
        "a": RNG.normal(size=(N_A, N_X)),
        "lba": -np.ones(N_A),
        "uba": np.ones(N_A),
        "lbx": -0.3 * np.ones(N_X),
        "ubx": 0.3 * np.ones(N_X),
    }


def _solver(name: str, limit: int | None = None) -> ca.Function:
    sparsity = {"h": ca.Sparsity.dense(N_X, N_X), "a": ca.Sparsity.dense(N_A, N_X)}
    opts = {"error_on_fail": False} | ({"daqp": {"iter_limit": limit}} if limit else {})
    return ca.conic(name, "daqp", sparsity, opts)


def _step(solver: ca.Function) -> ca.Function:
    """A Function around the solver (what a controller's step is): the QP data and initial
    multipliers in, the solution and multipliers out."""
    names = ["h", "g", "a", "lba", "uba", "lbx", "ubx", "lam_x0", "lam_a0"]
    sizes = [(N_X, N_X), (N_X, 1), (N_A, N_X), (N_A, 1), (N_A, 1), (N_X, 1), (N_X, 1),
             (N_X, 1), (N_A, 1)]  # fmt: skip
    args = {n: ca.MX.sym(n, *size) for n, size in zip(names, sizes, strict=True)}
    out = solver(**args)
    return ca.Function("qp_step", list(args.values()), [out["x"], out["lam_x"], out["lam_a"]],
                       names, ["x", "lam_x", "lam_a"])  # fmt: skip


def _compiled(step: ca.Function, limits: dict[str, int] | None = None) -> ca.Function:
    return compiled(step, "-O1", lambda s: patched(s, ("daqp_qp",), limits), ("daqpstat",))


def test_the_patch_marks_the_initial_active_set_and_sets_the_limit():
    cg = ca.CodeGenerator("qp_step.c")
    cg.add(_step(_solver("daqp_qp")))
    source = patched(cg.dump(), ("daqp_qp",), {"daqp_qp": 3})
    assert "DAQP's first working set, the initial multipliers'" in source
    assert source.count("p.settings.iter_limit = 3;") == 1
    with pytest.raises(ValueError, match="no generated function 'other'"):
        patched(cg.dump(), ("daqp_qp",), {"other": 3})


def test_warm_started_from_the_solution_or_from_a_wrong_set_the_c_solves_the_same_qp():
    """Started cold, from the optimal active set, and from the opposite of it (every active
    bound and row marked active at its other side), the compiled step's solution is CasADi's
    plugin's to 1e-9."""
    reference = _solver("daqp_qp")
    c_step = _compiled(_step(_solver("daqp_qp")))
    for _ in range(5):
        qp = _qp()
        sol = reference(**qp)
        x, lam_x, lam_a = (np.asarray(sol[k]).ravel() for k in ("x", "lam_x", "lam_a"))
        active = int(np.sum(np.abs(lam_x) > 1e-9) + np.sum(np.abs(lam_a) > 1e-9))
        assert active >= 3
        for lam0 in ((0 * lam_x, 0 * lam_a), (lam_x, lam_a), (-lam_x, -lam_a)):
            got = c_step(qp["h"], qp["g"], qp["a"], qp["lba"], qp["uba"], qp["lbx"], qp["ubx"],
                         *lam0)  # fmt: skip
            np.testing.assert_allclose(np.asarray(got[0]).ravel(), x, atol=1e-9)
            np.testing.assert_allclose(np.asarray(got[2]).ravel(), lam_a, atol=1e-8)


def test_the_iteration_limit_stops_the_c_short_of_the_cold_solution():
    """A limit of 2 iterations, cold: the compiled step's result is not the optimum (it needs
    more additions to the working set), while without a limit it is."""
    qp = _qp()
    x = np.asarray(_solver("daqp_qp")(**qp)["x"]).ravel()
    zeros = (np.zeros(N_X), np.zeros(N_A))
    args = [qp[k] for k in ("h", "g", "a", "lba", "uba", "lbx", "ubx")] + list(zeros)
    limited = _compiled(_step(_solver("daqp_qp", 2)), {"daqp_qp": 2})
    assert np.abs(np.asarray(limited(*args)[0]).ravel() - x).max() > 1e-3
