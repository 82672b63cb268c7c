"""The whole multiple-shooting QP: every decision of the plan a variable (torques, slips,
slacks, states), its Gauss-Newton Hessian 2 J'J + rho I, solved by CasADi's active-set
``qrqp`` warm started from the previous multipliers (the named tunings' route)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from controllers.nmpc.ocp import OCP
from controllers.nmpc.qp_form import QPForm
from controllers.nmpc.step import RtiQP, nan_count
from controllers.nmpc.tuning import NMPCTuning
from models.compiled import compiled

QRQP_QUIET = {"print_iter": False, "print_header": False, "print_info": False}


def multiple_shooting_form(
    ocp: OCP,
    tu: NMPCTuning,
    regularised: np.ndarray,
    plugin: str,
    options: Any,
    name: str,
) -> QPForm:
    """The multiple-shooting QP of ``ocp``, ``regularised`` the variables whose Hessian
    diagonal gets ``tu.rti_regularization`` (0 or 1 each), solved by ``plugin``."""
    w, par = ocp.w, ocp.par
    jac_res = ca.jacobian(ocp.res, w)
    hessian = 2 * ca.mtimes(jac_res.T, jac_res) + ca.diag(tu.rti_regularization * regularised)
    data = ca.Function("nmpc_qp_data", [w, par], [hessian, ca.gradient(ocp.J, w), ocp.G,
                                                   ca.jacobian(ocp.G, w)])  # fmt: skip
    # the linearisation (RK4 and its derivatives) is most of a Python RTI step in CasADi's
    # virtual machine; compiled once, cached by its source (measured at N = 20: 2.8 ms ->
    # 0.33 ms per call; 1.5 MB of C, gcc -O1 in ~10 s, -O2 in ~18 s and no faster)
    fast = compiled(data, "-O1")
    lbg, ubg = ocp.lbg, ocp.ubg

    def of(x: Any, p: Any, lbx: Any, ubx: Any) -> RtiQP:
        H, grad, g, A = data(x, p)
        return RtiQP(H, grad, A, lbg - g, ubg - g, lbx - x, ubx - x, None, None, nan_count(g))

    def at(x: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> RtiQP:
        H, grad, g, A = fast(x, p)
        g = np.asarray(g).ravel()
        nans = float(np.sum(~np.isfinite(g)))
        return RtiQP(H, grad, A, lbg - g, ubg - g, lbx - x, ubx - x, None, None, nans)

    sparsity = {"h": data.sparsity_out(0), "a": data.sparsity_out(3)}
    return QPForm(name, plugin, data, sparsity, of, at, options)


def build(ocp: OCP, tu: NMPCTuning) -> QPForm:
    """The whole QP by qrqp (``qp_max_iter``: its active-set iteration limit)."""

    def options(limit: int | None) -> dict[str, Any]:
        return QRQP_QUIET | ({"max_iter": limit} if limit else {})

    return multiple_shooting_form(ocp, tu, np.ones(ocp.w.numel()), "qrqp", options, "whole")
