"""A dense QP handed to DAQP as the least-distance problem DAQP solves, its transformation
computed by the step itself, over the nonzeros the QP's rows have.

DAQP solves min 1/2 y'Hy + g'y s.t. lb <= A y <= ub through the least-distance problem in
u = R y (H = R'R): min 1/2 |u + v|^2 with v = R^-T g and the rows M = A R^-1. Given a full H,
DAQP forms M itself, densely: m n (n + 1) / 2 multiply-adds over every row, whatever zeros the
rows have (measured on the condensed NMPC's trace: 0.86 M of its 2.9 M instructions a step, the
largest part). Given H = I, it takes the rows as they are.

The condensed NMPC's rows have a structure that product keeps: a row of interval k depends on
the move blocks up to k's (and on the slacks), so with the variables ordered from the last
block to the first, slacks last, each row's nonzeros are a trailing run of columns, and a
trailing run times the upper-triangular R^-1 is again that run. Here R, R^-1, v and M are SX
expressions of H, g and A, scalar by scalar over the structural nonzeros: the product costs
the sum over the rows of w (w + 1) / 2 for a row's w nonzeros, in straight-line C, where DAQP's
loop takes about 8 instructions per multiply-add over every entry. The variables' own bounds
become the first n rows (R^-1's rows), so DAQP sees no simple bounds.

The QP is the same: u = R P y (P the reordering), the cost is the same function of y, each
row's value is the same number, so the multipliers are the QP's own (a bound's the multiplier
of its row). The solver built here has a conic's signature and results, so the step, its KKT
test and the warm start are unchanged.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

# a conic's inputs and results, in CasADi's order
CONIC_IN = ("h", "g", "a", "lba", "uba", "lbx", "ubx", "x0", "lam_x0", "lam_a0", "q", "p")
CONIC_OUT = ("x", "cost", "lam_a", "lam_x")


def upper_inverse(R: ca.SX) -> ca.SX:
    """R^-1 of the upper-triangular ``R`` by back substitution, with R's upper-triangular
    sparsity (its structural zeros kept, so that a product with it skips them)."""
    n = R.shape[0]
    inverse = ca.SX(ca.Sparsity.upper(n))
    for j in range(n):
        column: dict[int, Any] = {}
        for i in range(j, -1, -1):
            known = sum((R[i, k] * column[k] for k in range(i + 1, j + 1)), ca.SX(0))
            column[i] = ((1.0 if i == j else 0.0) - known) / R[i, i]
            inverse[i, j] = column[i]
    return inverse


def ldp_transform(h: ca.Sparsity, a: ca.Sparsity, order: np.ndarray) -> ca.Function:
    """``nmpc_ldp``: (H, g, A, lba, uba, lbx, ubx) -> (M, v, lb, ub, R_inv): the QP in the
    variables ``order`` (a permutation: the QP's variable of each new position) as its
    least-distance problem, the variables' bounds the first rows of M (R^-1's), then A's rows
    times R^-1; R_inv maps u back to the reordered variables (y[order] = R_inv u)."""
    n = h.size1()
    H, A = ca.SX.sym("H", h), ca.SX.sym("A", a)
    g, lbx, ubx = (ca.SX.sym(name, n) for name in ("g", "lbx", "ubx"))
    lba, uba = (ca.SX.sym(name, a.size1()) for name in ("lba", "uba"))
    H_p, A_p = ca.densify(H)[order, order], A[:, order]
    R = ca.chol(H_p)
    R_inv = upper_inverse(R)
    M = ca.vertcat(R_inv, ca.mtimes(A_p, R_inv))
    v = ca.mtimes(R_inv.T, g[order])
    lower, upper = ca.vertcat(lbx[order], lba), ca.vertcat(ubx[order], uba)
    return ca.Function("nmpc_ldp", [H, g, A, lba, uba, lbx, ubx], [M, v, lower, upper, R_inv],
                       ["h", "g", "a", "lba", "uba", "lbx", "ubx"],
                       ["m", "v", "lower", "upper", "r_inv"])  # fmt: skip


def ldp_solver(
    name: str, h: ca.Sparsity, a: ca.Sparsity, order: np.ndarray, options: dict[str, Any]
) -> ca.Function:
    """A conic ``name`` of the QP with H's and A's sparsity ``h``, ``a``: its least-distance
    problem in the variables ``order`` (:func:`ldp_transform`) by DAQP (the conic ``name``_ldp,
    with ``options``), its result mapped back (y, the bounds' and rows' multipliers), the warm
    start's multipliers mapped likewise; the cost is the QP's, 1/2 y'Hy + g'y."""
    n, m = h.size1(), a.size1()
    transform = ldp_transform(h, a, order)
    empty, rows = ca.Sparsity.dense(0, 1), ca.Sparsity.dense(m)
    sizes = dict.fromkeys(CONIC_IN, ca.Sparsity.dense(n)) | {"h": h, "a": a, "q": empty, "p": empty}
    sizes |= dict.fromkeys(("lba", "uba", "lam_a0"), rows)
    inputs = {key: ca.MX.sym(key, sizes[key]) for key in CONIC_IN}
    M, v, lower, upper, R_inv = transform(*(inputs[key] for key in transform.name_in()))
    # DAQP's conic for min 1/2 u'u + v'u: it detects the diagonal Hessian and forms no product
    conic = ca.conic(f"{name}_ldp", "daqp", {"h": ca.Sparsity.diag(n), "a": M.sparsity()},
                     options)  # fmt: skip
    back = np.argsort(order)
    warm = ca.vertcat(inputs["lam_x0"][order], inputs["lam_a0"])
    out = conic(h=ca.DM.eye(n), g=v, a=M, lba=lower, uba=upper, lbx=-ca.inf, ubx=ca.inf,
                lam_a0=warm)  # fmt: skip
    lam = out["lam_a"]
    results = {"x": ca.mtimes(R_inv, out["x"])[back], "cost": out["cost"],
               "lam_a": lam[n:], "lam_x": lam[:n][back]}  # fmt: skip
    return ca.Function(name, [inputs[key] for key in CONIC_IN],
                       [results[key] for key in CONIC_OUT], list(CONIC_IN),
                       list(CONIC_OUT))  # fmt: skip
