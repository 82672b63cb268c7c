"""The NMPC's Gauss-Newton QP condensed onto its torques and slacks, for DAQP's dual active set.

The multiple-shooting QP (:mod:`controllers.nmpc.qp_whole`) has, per interval, the step of the
torques du_k, the slips dkappa_k, the slacks ds_k and the next state dz_{k+1} as variables,
and two kinds of equality rows: the quasi-static wheel equations (4 per interval) and the
shooting gaps (5). Both are eliminated exactly here:

- **the slips** by the implicit function theorem: the linearised wheel equations
  qs + Q_z dz_k + Q_u du_k + Q_kappa dkappa_k = 0 give dkappa_k = K_c + K_z dz_k + K_u du_k, one
  4 x 4 solve per interval (the wheels couple through the load transfer). The slip stays a
  function of the torque rather than becoming the decision because the torques carry the
  simple bounds (motor map, friction brakes) an active-set solver handles cheapest, and the
  slip bounds are few rows;
- **the states** by condensing: dz_{k+1} = a_k + A_k dz_k + B_k du_k, so every dz_k is affine
  in the initial state's step and u_0 ... u_{k-1}.

What is left is a dense QP in y = (du_k, ds_k) for k = 0 ... N-1 and one slack sigma of the
slip bounds (7 N + 1 variables; with move blocking one (du, ds) per block of intervals, the
torques and slacks held over it): the torque and slack limits are simple bounds; the soft
envelopes (4 per interval), the slip bounds (each side a row, 8) and the car's minimum speed (1)
are general rows.

The slip bounds are soft (kappa_lo - sigma <= kappa <= kappa_hi + sigma, sigma >= 0 priced
linearly at :data:`SLIP_PENALTY`: an exact penalty, so sigma is zero where the bounds can be
met). They are the pure-slip peak, where the tyre's slope and so the wheel equations' Jacobian in
the slips vanish: a plan at its peak slip makes the eliminated slips' sensitivity to the torques
unbounded, and the linearised bounds can then be impossible to meet (measured in the standard
study's sine with dwell at 6.5A: Clarabel finds the hard-bounded QP infeasible, as DAQP does, and
feasible without the slip rows). The multiple-shooting QP, whose slips are variables, has no such
singularity; making the slips the condensed QP's decisions and the friction torques their
explicit outputs would remove it here too. Its Hessian is 2 J_c' J_c + rho I, J_c the residuals'
Jacobian composed with the elimination (the torque-rate residuals' part is constant: it is
computed once, as numbers, and is zero inside a move block); the multiple-shooting QP's
regularisation rho on the eliminated slips and states has no counterpart (they are not
variables), so the two QPs agree exactly when that QP regularises only the torques and slacks
(``tests/test_nmpc_condensed.py``).

All variables are the plan's scaled ones (:data:`controllers.nmpc.layout.Z_SCALE`,
:data:`controllers.nmpc.layout.KAPPA_SCALE`); the QP's step maps back to the whole plan's step,
d = S y + c, so the plan, its shift and the warm start stay the multiple-shooting plan's.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from controllers.nmpc.layout import KAPPA_SCALE, Z_SCALE, PlanLayout
from controllers.nmpc.ocp import N_PAR, OCP, envelope_bounds, stage_terms
from controllers.nmpc.qp_form import QPForm
from controllers.nmpc.step import RtiQP
from controllers.nmpc.tuning import NMPCTuning
from models.compiled import compiled

_PLAN = PlanLayout(1)
NZ, NU, NK, NS = _PLAN.nz, _PLAN.nu, _PLAN.nk, _PLAN.ns  # state, torques, slips, slacks
# the price of the slip bounds' slack sigma [per unit of scaled slip]: large against the slip
# rows' multipliers, so that a QP whose bounds can be met has sigma = 0 (then its step is the
# hard-bounded one: tests/test_nmpc_condensed.py, on recorded closed-loop QPs)
SLIP_PENALTY = 1e3


class StageBlocks(NamedTuple):
    """:func:`stage_blocks`' Function and its residuals' constant part: the residuals (by
    index) independent of the state whose Jacobians in du and du_last are constants (the
    torque-rate terms), which the condensing takes as numbers (exact zeros included: inside a
    move block a held torque's rate is zero), and those Jacobians."""

    function: ca.Function
    linear: list[int]
    nonlinear: list[int]  # the others: the Function's R_z, R_u and R_last rows
    R_u: ca.DM
    R_last: ca.DM


def stage_blocks(
    terms: Any, step: ca.Function, z_scale: np.ndarray, kappa_scale: float
) -> StageBlocks:
    """``nmpc_stage_blocks``: one interval's elimination and cost blocks at its linearisation
    point (SX, scaled variables). ``terms(z, u, kappa, s, u_last, par)`` -> (rows, residuals,
    rest) as :func:`controllers.nmpc.ocp.stage_terms` gives them (z [SI], kappa [-]).

    Its Function returns K_c, K_z, K_u (dkappa), a, A, B (dz_next), the residuals r and the
    Jacobians in dz, du, du_last (the slips eliminated) of those not in
    :attr:`StageBlocks.linear`, the cost's gradient in dz, du, ds, the envelope rows e and
    their Jacobians in dz and ds."""
    z, u, kappa = ca.SX.sym("z", NZ), ca.SX.sym("u", NU), ca.SX.sym("kappa", NK)
    s, z_next, u_last = ca.SX.sym("s", NS), ca.SX.sym("z_next", NZ), ca.SX.sym("u_last", NU)
    par = ca.SX.sym("par", 5)
    delta, _, _, _, mu = (par[i] for i in range(5))
    scale = ca.DM(z_scale)
    rows, residuals, rest = terms(z * scale, u, kappa * kappa_scale, s, u_last, par)
    qs, envelope = rows[0], ca.vertcat(*rows[1:])
    gap = z_next * scale - step(z * scale, u, kappa * kappa_scale, delta, mu)
    res = ca.vertcat(*residuals)
    # one Jacobian of everything in every local variable (separate ones would each sweep the
    # RK4 and tyre expressions again), sliced into its blocks
    v = ca.vertcat(z, u, kappa, s, z_next, u_last)
    stacked = ca.vertcat(qs, gap, res, envelope, rest)
    jac = ca.jacobian(stacked, v)
    rows = np.cumsum([0, NK, NZ, res.numel(), envelope.numel(), 1])
    cols = np.cumsum([0, NZ, NU, NK, NS, NZ, NU])

    def block(row: int, col: int) -> Any:
        return jac[rows[row] : rows[row + 1], cols[col] : cols[col + 1]]

    QS, GAP, RES, ENV, REST = range(5)
    Z, U, KAPPA, S, _, LAST = range(6)
    # the slips from the linearised wheel equations (their Jacobian in kappa is regular: each
    # wheel's slope is the tyre's, away from the peak slip the bounds keep it from)
    K = -ca.solve(block(QS, KAPPA), ca.horzcat(qs, block(QS, Z), block(QS, U)))
    K_c, K_z, K_u = K[:, 0], K[:, 1 : 1 + NZ], K[:, 1 + NZ :]
    # the next state from the linearised gap (its Jacobian in z_next is diag(scale))
    inverse = ca.diag(1.0 / scale)
    G_kappa = block(GAP, KAPPA)
    a = -inverse @ (gap + G_kappa @ K_c)
    A = -inverse @ (block(GAP, Z) + G_kappa @ K_z)
    B = -inverse @ (block(GAP, U) + G_kappa @ K_u)  # the first term 0: the slips drive z
    R_kappa = block(RES, KAPPA)
    r = res + R_kappa @ K_c
    R_z = block(RES, Z) + R_kappa @ K_z
    R_u = block(RES, U) + R_kappa @ K_u
    R_last = block(RES, LAST)

    def constant(M: Any, i: int) -> bool:
        return all(M[i, j].is_constant() for j in range(M.size2()))

    linear = [i for i in range(res.numel()) if R_z[i, :].nnz() == 0
              and constant(R_u, i) and constant(R_last, i)]  # fmt: skip
    nonlinear = [i for i in range(res.numel()) if i not in linear]
    grad_kappa = block(REST, KAPPA).T
    grad_z = block(REST, Z).T + K_z.T @ grad_kappa
    grad_u = block(REST, U).T + K_u.T @ grad_kappa
    grad_s = block(REST, S).T
    E_z, E_s = block(ENV, Z), block(ENV, S)
    names_in = ["z", "u", "kappa", "s", "z_next", "u_last", "par"]
    names_out = ["K_c", "K_z", "K_u", "a", "A", "B", "r", "R_z", "R_u", "R_last",
                 "grad_z", "grad_u", "grad_s", "e", "E_z", "E_s"]  # fmt: skip
    function = ca.Function(
        "nmpc_stage_blocks",
        [z, u, kappa, s, z_next, u_last, par],
        [K_c, K_z, K_u, a, A, B, r, R_z[nonlinear, :], R_u[nonlinear, :], R_last[nonlinear, :],
         grad_z, grad_u, grad_s, envelope, E_z, E_s],
        names_in,
        names_out,
    )  # fmt: skip
    return StageBlocks(function, linear, nonlinear, ca.DM(R_u[linear, :]),
                       ca.DM(R_last[linear, :]))  # fmt: skip


def condensed_qp(
    blocks: StageBlocks,
    w: Any,
    par: Any,
    lbx: Any,
    ubx: Any,
    move_blocks: tuple[int, ...],
    slack_blocks: tuple[int, ...],
    envelope_bounds: tuple[list[float], list[float]],
    regularization: float,
) -> RtiQP:
    """The condensed QP at the plan ``w`` (the multiple-shooting layout: z_0, then per interval
    u, kappa, s, z_next; scaled) with parameters ``par`` (delta, decel, r_des, v_des, mu,
    u_prev [kN m]) and the plan's bounds ``lbx``/``ubx``, as MX expressions.

    ``move_blocks`` and ``slack_blocks``: the intervals of each block of the horizon (each
    summing to N) over which the torques, and the slacks, are held after the step; the variables
    are one du per move block, then one ds per slack block. Held absolutely: every interval of a
    block takes its first interval's plan plus the step (the shifted plan's values inside a
    block need not be equal), so an interval's step is E y + c with c the difference to its
    block's first interval."""
    plan = PlanLayout(sum(move_blocks))
    n_u = len(move_blocks) * NU
    n_s = n_u + len(slack_blocks) * NS
    n_y = n_s + 1  # the slip bounds' slack last
    env_lo, env_hi = (ca.DM(b[NK:]) for b in envelope_bounds)

    def firsts(blocks: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Each interval's block and its block's first interval."""
        block_of = np.repeat(np.arange(len(blocks)), blocks)
        return block_of, np.r_[0, np.cumsum(blocks)][block_of]

    def pick(start: int, size: int) -> ca.DM:
        rows = np.zeros((size, n_y))
        rows[np.arange(size), start + np.arange(size)] = 1.0
        return ca.DM(ca.sparsify(ca.DM(rows)))

    def held(k: int, first: int, offset: int, size: int) -> Any:
        """Interval k's step's constant part in its ``size`` entries at ``offset``, held at
        interval ``first``'s."""
        if first == k:
            return ca.MX(size, 1)
        here, there = plan.start(k) + offset, plan.start(first) + offset
        return w[there : there + size] - w[here : here + size]

    u_block, u_first = firsts(move_blocks)
    s_block, s_first = firsts(slack_blocks)
    u_picks = [pick(b * NU, NU) for b in range(len(move_blocks))]
    s_picks = [pick(n_u + b * NS, NS) for b in range(len(slack_blocks))]
    slip_slack = pick(n_s, 1)
    S_z, c_z = ca.MX(NZ, n_y), lbx[:NZ] - w[:NZ]  # z_0 is pinned to the measurement
    S_parts: list[Any] = [S_z]
    c_parts: list[Any] = [c_z]
    J_rows: list[Any] = []
    r_rows: list[Any] = []
    J_lin: list[ca.DM] = []
    r_lin_rows: list[Any] = []
    grad = ca.MX(n_y, 1)
    A_rows: list[Any] = []
    lo_rows: list[Any] = []
    hi_rows: list[Any] = []
    # a variable within every bound of the intervals it holds
    lby: list[Any] = [-ca.inf] * n_y
    uby: list[Any] = [ca.inf] * n_y
    # the previous command is fixed: no variable moves it
    u_last, E_last, c_last = par[5:], ca.DM(NU, n_y), ca.MX(NU, 1)
    for k in range(plan.horizon):
        base = plan.start(k)
        u_k, kappa_k, s_k = w[plan.u(k)], w[plan.kappa(k)], w[plan.slack(k)]
        z_next = w[plan.z_next(k)]
        z_k = w[plan.z_next(k - 1)] if k else w[:NZ]
        out = blocks.function(z_k, u_k, kappa_k, s_k, z_next, u_last, par[:5])
        K_c, K_z, K_u, a, A, B, r_all_k, R_z, R_u, R_last, g_z, g_u, g_s, e, E_z, E_s = out
        r, r_lin = r_all_k[blocks.nonlinear], r_all_k[blocks.linear]
        E_u, E_sk = u_picks[u_block[k]], s_picks[s_block[k]]
        c_u, c_s = held(k, u_first[k], 0, NU), held(k, s_first[k], NU + NK, NS)
        S_kappa, c_kappa = K_z @ S_z + K_u @ E_u, K_c + K_z @ c_z + K_u @ c_u
        J_k = R_z @ S_z + R_u @ E_u + R_last @ E_last
        J_rows.append(J_k)
        r_rows.append(r + R_z @ c_z + R_u @ c_u + R_last @ c_last)
        # the linear residuals' Jacobian in y as numbers
        J_lin.append(ca.sparsify(blocks.R_u @ E_u + blocks.R_last @ E_last))
        r_lin_rows.append(r_lin + blocks.R_u @ c_u + blocks.R_last @ c_last)
        grad += S_z.T @ g_z + E_u.T @ g_u + E_sk.T @ g_s
        # the envelopes, then the slip bounds (each side a row, softened by the slip slack),
        # on this interval
        e_lin = e + E_z @ c_z + E_s @ c_s
        slack_k = ca.repmat(slip_slack, NK, 1)
        A_rows += [E_z @ S_z + E_s @ E_sk, S_kappa + slack_k, S_kappa - slack_k]
        lo_rows += [env_lo - e_lin, lbx[plan.kappa(k)] - kappa_k - c_kappa,
                    -ca.DM.inf(NK)]  # fmt: skip
        hi_rows += [env_hi - e_lin, ca.DM.inf(NK),
                    ubx[plan.kappa(k)] - kappa_k - c_kappa]  # fmt: skip
        for start, at, offset, size in (
            (u_block[k] * NU, u_k + c_u, 0, NU),
            (n_u + s_block[k] * NS, s_k + c_s, NU + NK, NS),
        ):
            for i in range(size):
                lby[start + i] = ca.fmax(lby[start + i], lbx[base + offset + i] - at[i])
                uby[start + i] = ca.fmin(uby[start + i], ubx[base + offset + i] - at[i])
        S_next, c_next = A @ S_z + B @ E_u, a + A @ c_z + B @ c_u
        # the car's minimum speed on the next state (its other bounds are infinite)
        A_rows.append(S_next[0, :])
        lo_rows.append(lbx[plan.z_next(k).start] - z_next[0] - c_next[0])
        hi_rows.append(ca.DM.inf())
        S_parts += [E_u, S_kappa, E_sk, S_next]
        c_parts += [c_u, c_kappa, c_s, c_next]
        S_z, c_z, u_last, E_last, c_last = S_next, c_next, u_k, E_u, c_u
    lby[n_s], uby[n_s] = 0.0, ca.inf
    grad += SLIP_PENALTY * slip_slack.T
    J, r_all = ca.vertcat(*J_rows), ca.vertcat(*r_rows)
    L = ca.vertcat(*J_lin)
    H_lin = ca.sparsify(2 * (L.T @ L) + regularization * ca.DM.eye(n_y))
    H = 2 * (J.T @ J) + H_lin
    g = 2 * (J.T @ r_all) + 2 * (L.T @ ca.vertcat(*r_lin_rows)) + grad
    c_all = ca.vertcat(*c_parts)
    nans = ca.sum1(g != g) + ca.sum1(c_all != c_all)
    return RtiQP(
        H, g, ca.vertcat(*A_rows), ca.vertcat(*lo_rows), ca.vertcat(*hi_rows),
        ca.vertcat(*lby), ca.vertcat(*uby), ca.vertcat(*S_parts), c_all, nans,
    )  # fmt: skip


def build(ocp: OCP, tu: NMPCTuning) -> QPForm:
    """The condensed QP of ``ocp`` with ``tu``'s move and slack blocks, by DAQP
    (``qp_max_iter``: its iteration limit); a fallback restarts the plan cold (the shifted plan
    keeps the slips at the peak where the elimination is singular:
    :func:`controllers.nmpc.step.rti_step_function`)."""
    w, par = ocp.w, ocp.par
    blocks = stage_blocks(
        lambda z, u, kappa, s, u_last, p: stage_terms(tu, ocp.point, z, u, kappa, s, u_last,
                                                      *(p[i] for i in range(N_PAR))),
        ocp.step, Z_SCALE, KAPPA_SCALE,
    )  # fmt: skip
    lbx, ubx = ca.MX.sym("lbx", w.numel()), ca.MX.sym("ubx", w.numel())
    qp = condensed_qp(blocks, w, par, lbx, ubx, tu.blocks("move_blocks"),
                      tu.blocks("slack_blocks"), envelope_bounds(tu),
                      tu.rti_regularization)  # fmt: skip
    data = ca.Function("nmpc_condensed_qp", [w, par, lbx, ubx], list(qp),
                       ["w", "p", "lbx", "ubx"], list(RtiQP._fields))  # fmt: skip

    # compiled where the Python SQP needs it (rti_iterations > 1, the tests): the real-time
    # iteration runs the compiled step, which has these data inside
    @functools.cache
    def fast() -> ca.Function:
        return compiled(data, "-O1")

    def at(x: np.ndarray, p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> RtiQP:
        H, g, A, *vectors, S, c, nans = fast()(x, p, lo, hi)
        lba, uba, lbd, ubd = (np.asarray(v).ravel() for v in vectors)
        return RtiQP(H, g, A, lba, uba, lbd, ubd, S.sparse(), np.asarray(c).ravel(),
                     float(nans))  # fmt: skip

    def of(x: Any, p: Any, lo: Any, hi: Any) -> RtiQP:
        return RtiQP(*data(x, p, lo, hi))

    def options(limit: int | None) -> dict[str, Any]:
        return {"daqp": {"iter_limit": limit}} if limit else {}

    sparsity = {"h": data.sparsity_out(0), "a": data.sparsity_out(2)}
    return QPForm("condensed", "daqp", data, sparsity, of, at, options, restart=True)
