"""The NMPC's Gauss-Newton QP condensed onto its motor torque, slips and slacks, for DAQP's dual
active set.

The multiple-shooting QP (:mod:`controllers.nmpc.qp_whole`) has, per interval, the step of the
torques du_k, the slips dkappa_k, the slacks ds_k and the next state dz_{k+1} as variables,
and two kinds of equality rows: the quasi-static wheel equations (4 per interval) and the
shooting gaps (5). Both are eliminated exactly here:

- **the friction torques** by the wheel equations, R F_x,i(z_k, kappa_k) + M_br,i + I_w du/R = 0
  (Appendix 1) with M_br,i wheel i's friction torque plus, at the front, half the motor's (eqs
  9-12): the equations are linear in the friction torques with the identity as their Jacobian,
  so the linearised ones give dM_br = U_c + U_z dz_k + U_v dv_k explicitly, v = (M_rb, kappa),
  regular at every slip. The slips are the decisions, bounded by the pure-slip peak as simple
  bounds, and each torque is what its wheel's slip needs. The opposite elimination (the slips
  from the torques, by the implicit function theorem) divides by the tyre's slope, which
  vanishes at the peak: a plan at its peak slip made the slips' sensitivity to the torques
  unbounded, the linearised slip bounds impossible to meet and the wheels lock beyond the
  road's friction (measured with that form: all four locked on mu 0.1 at 1.18 and 1.72 m/s^2);
- **the states** by condensing: dz_{k+1} = a_k + A_k dz_k + B_k dv_k (the slips drive the
  body), so every dz_k is affine in the initial state's step and v_0 ... v_{k-1}.

What is left is a dense QP in y = (dv_k, ds_k) for k = 0 ... N-1 and one slack sigma of the
friction-torque and speed bounds (7 N + 1 variables; with move blocking one (dv, ds) per block of
intervals, the motor torque, slips and slacks held over it, the friction torques free to follow
the state): the motor torque, slip and slack limits are simple bounds; the soft envelopes (4
per interval), the friction torques' bounds (each side a row, 8) and the car's minimum speed (1)
are general rows.

The friction-torque bounds and the minimum speed are soft (lo - sigma <= M_br <= hi + sigma,
u_f + sigma >= u_min, sigma >= 0 priced linearly at :data:`SOFT_ROW_PENALTY`: an exact penalty,
so sigma is zero where the bounds can be met): at the peak slip a torque's linearisation is flat
in its slip, and in the last second of a stop the shifted plan predicts the car at rest within
the horizon, where the slips' trust region (``slip_step_limit``) cannot release the brakes fast
enough to keep the speed's bound (measured: Clarabel finds that QP infeasible); a QP whose rows
could not be met would have no solution. Its Hessian is 2 J_c' J_c + diag(rho, c), J_c the
residuals' Jacobian composed with the elimination, rho the regularisation of the motor torque and
slips and c the slacks' curvature (:data:`SLACK_CURVATURE`, sized for single precision); the
multiple-shooting QP's regularisation on the eliminated friction torques and states has no
counterpart (they are not variables), so the two QPs agree exactly when that QP regularises
only the motor torque and slips by rho and its slacks by c (``tests/test_nmpc_condensed.py``).

All variables are the plan's scaled ones (:data:`controllers.nmpc.layout.Z_SCALE`,
:data:`controllers.nmpc.layout.KAPPA_SCALE`); the QP's step maps back to the whole plan's step,
d = S y + c, so the plan, its shift and the warm start stay the multiple-shooting plan's.
"""

from __future__ import annotations

import functools
from typing import Any, Literal

import casadi as ca
import numpy as np

from controllers.nmpc.layout import KAPPA_SCALE, Z_SCALE, PlanLayout
from controllers.nmpc.ocp import N_PAR, OCP, envelope_bounds, stage_terms
from controllers.nmpc.qp_form import QPForm
from controllers.nmpc.step import RtiQP, nan_count
from controllers.nmpc.tuning import NMPCTuning
from models.compiled import compiled
from models.layout import WHEEL_TORQUES

_PLAN = PlanLayout(1)
NZ, NU, NK, NS = _PLAN.nz, _PLAN.nu, _PLAN.nk, _PLAN.ns  # state, torques, slips, slacks
NB = NU - 1  # the friction torques (eliminated); the motor's torque follows them in u
NV = NU - NB + NK  # the decisions v = (M_rb, kappa), next to each other in the plan
SLIPS = slice(NU - NB, NV)  # the slips in v, after the motor torque
# the price of the soft rows' slack sigma [per kN m of friction torque, per scaled speed]:
# large against those rows' multipliers, so that a QP whose bounds can be met has sigma = 0
# (then its step is the hard-bounded one: tests/test_nmpc_condensed.py, on recorded QPs)
SOFT_ROW_PENALTY = 1e3
# the largest condensing written in SX [SX instructions]; its C's compile time grows faster than
# its size (gcc 12, measured): five blocks of 4 intervals take 154 k, a 2 MB library, gcc -O2 in
# 75 s; ten free intervals 196 k, -O2 in 6 min at 2.5 GB of memory; every interval of 20 free
# (103 variables) 36 MB of C, on which gcc -O1 had taken 12 GB after 8 minutes (stopped)
SX_CONDENSING_LIMIT = 160_000
# the slacks' curvature in the QP's Hessian [per scaled slack unit^2], beside their exact
# penalty (SOFT_ROW_PENALTY, the envelopes' w_slack: 1e3 each), sized for single precision
# (measured on energy_rti_condensed's package trace). With the regularisation alone (1e-4) a
# slack's unconstrained minimum, -price / curvature, lies at -1e7, and DAQP's dual active set
# computes each slack as a difference of numbers that large, which float (6e-8 relative)
# resolves to 0.6: the float step failed its KKT test on 268 of 500 samples. DAQP's
# least-distance problem carries price^2 / curvature per slack in its objective: at 1.0 that is
# 3e6 for the three slacks, whose float resolution (0.25) hides the objective's progress, and
# one warm solve cycled between two rows until DAQP's guard stopped it (51 iterations). At 100
# the objective is 3e4 and no solve cycles; the quadratic term costs 50 per unit squared
# against the price's 1e3 per unit, so it moves a slack only where the price already has (the
# penalty stays exact: a slack is 0 wherever its rows can be met)
SLACK_CURVATURE = 100.0
STAGE_OUTPUTS = ("U_c", "U_z", "U_v", "a", "A", "B", "r", "R_z", "R_v", "R_last", "grad_z",
                 "grad_v", "grad_s", "e", "E_z", "E_s")  # fmt: skip


def stage_blocks(
    terms: Any, step: ca.Function, z_scale: np.ndarray, kappa_scale: float
) -> ca.Function:
    """``nmpc_stage_blocks``: one interval's elimination and cost blocks at its linearisation
    point (SX, scaled variables). ``terms(z, u, kappa, s, u_last, par)`` -> (rows, residuals,
    rest) as :func:`controllers.nmpc.ocp.stage_terms` gives them (z [SI], kappa [-]).

    It returns (:data:`STAGE_OUTPUTS`) the torques' step du = U_c + U_z dz + U_v dv (the
    friction torques eliminated, the motor's the decision), a, A, B (dz_next), the residuals r
    and their Jacobians in dz, dv (through du and dkappa) and in the previous interval's du,
    the cost's gradient in dz, dv, ds, the envelope rows e and their Jacobians in dz and ds."""
    z, u, kappa = ca.SX.sym("z", NZ), ca.SX.sym("u", NU), ca.SX.sym("kappa", NK)
    s, z_next, u_last = ca.SX.sym("s", NS), ca.SX.sym("z_next", NZ), ca.SX.sym("u_last", NU)
    par = ca.SX.sym("par", N_PAR)
    delta, _, _, _, mu = (par[i] for i in range(N_PAR))
    scale = ca.DM(z_scale)
    rows, residuals, rest = terms(z * scale, u, kappa * kappa_scale, s, u_last, par)
    qs, envelope = rows[0], ca.vertcat(*rows[1:])
    gap = z_next * scale - step(z * scale, u, kappa * kappa_scale, delta, mu)
    res = ca.vertcat(*residuals)
    # one Jacobian of everything in every local variable (separate ones would each sweep the
    # RK4 and tyre expressions again), sliced into its blocks
    local = ca.vertcat(z, u, kappa, s, z_next, u_last)
    jac = ca.jacobian(ca.vertcat(qs, gap, res, envelope, rest), local)
    rows_at = np.cumsum([0, NK, NZ, res.numel(), envelope.numel(), 1])
    cols_at = np.cumsum([0, NZ, NU, NK, NS, NZ, NU])

    def block(row: int, col: int) -> Any:
        return jac[rows_at[row] : rows_at[row + 1], cols_at[col] : cols_at[col + 1]]

    QS, GAP, RES, ENV, REST = range(5)
    Z, U, KAPPA, S, _, LAST = range(6)
    # the wheel equations' Jacobian in the friction torques: constant (eqs 9-12; evalf
    # refuses anything else), so the elimination is a product with its inverse, at any slip
    inverse_b = ca.inv(ca.evalf(block(QS, U)[:, :NB]))
    Q_v = ca.horzcat(block(QS, U)[:, NB:], block(QS, KAPPA))
    motor = ca.horzcat(ca.DM.ones(1, 1), ca.DM.zeros(1, NK))
    U_c = ca.vertcat(-inverse_b @ qs, 0.0)
    U_z = ca.vertcat(-inverse_b @ block(QS, Z), ca.DM.zeros(1, NZ))
    U_v = ca.vertcat(-inverse_b @ Q_v, motor)
    P = ca.horzcat(ca.DM.zeros(NK, 1), ca.DM.eye(NK))  # dkappa from dv

    def in_v(b: int) -> Any:
        """Row block ``b``'s Jacobian in dv, through du and dkappa."""
        return block(b, U) @ U_v + block(b, KAPPA) @ P

    # the next state from the linearised gap (its Jacobian in z_next is diag(scale))
    inverse = ca.diag(1.0 / scale)
    G_u = block(GAP, U)
    a = -inverse @ (gap + G_u @ U_c)
    A = -inverse @ (block(GAP, Z) + G_u @ U_z)
    B = -inverse @ in_v(GAP)
    r = res + block(RES, U) @ U_c
    R_z = block(RES, Z) + block(RES, U) @ U_z
    grad_u = block(REST, U).T
    grad_z = block(REST, Z).T + U_z.T @ grad_u
    grad_v = in_v(REST).T
    outputs = [U_c, U_z, U_v, a, A, B, r, R_z, in_v(RES), block(RES, LAST), grad_z, grad_v,
               block(REST, S).T, envelope, block(ENV, Z), block(ENV, S)]  # fmt: skip
    names_in = ["z", "u", "kappa", "s", "z_next", "u_last", "par"]
    # called, not inlined, where an SX expression calls it (the condensing, per interval)
    return ca.Function("nmpc_stage_blocks", [z, u, kappa, s, z_next, u_last, par], outputs,
                       names_in, list(STAGE_OUTPUTS), {"never_inline": True})  # fmt: skip


def condensed_qp(
    blocks: ca.Function,
    w: Any,
    par: Any,
    lbx: Any,
    ubx: Any,
    move_blocks: tuple[int, ...],
    slack_blocks: tuple[int, ...],
    envelope_bounds: tuple[list[float], list[float]],
    regularization: float,
    slip_step_limit: float | None = None,
    hold: Literal["absolute", "relative"] = "absolute",
) -> RtiQP:
    """The condensed QP at the plan ``w`` (the multiple-shooting layout: z_0, then per interval
    u, kappa, s, z_next; scaled) with parameters ``par`` (delta, decel, r_des, v_des, mu,
    u_prev [kN m]) and the plan's bounds ``lbx``/``ubx``, as SX or MX expressions alike
    (:func:`build` condenses in SX); ``blocks``: :func:`stage_blocks`' Function.

    ``move_blocks`` and ``slack_blocks``: the intervals of each block of the horizon (each
    summing to N) over which the motor torque and slips, and the slacks, are held after the
    step; the variables are one dv per move block, then one ds per slack block. ``hold``
    absolute: every interval of a block takes its first interval's plan plus the step (the
    shifted plan's values inside a block need not be equal), so an interval's step is E y + c
    with c the difference to its block's first interval; relative: every interval takes its own
    plan plus the step (c = 0). ``slip_step_limit``: the trust region of every slip's step [-]
    (none: the slip bounds only)."""
    plan = PlanLayout(sum(move_blocks))
    symbolic = type(w)  # SX or MX: zeros of either
    n_v = len(move_blocks) * NV
    n_s = n_v + len(slack_blocks) * NS
    n_y = n_s + 1  # the soft rows' slack sigma last
    env_lo, env_hi = (ca.DM(b[NK:]) for b in envelope_bounds)  # after the wheel rows

    def firsts(lengths: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Each interval's block and its block's first interval."""
        block_of = np.repeat(np.arange(len(lengths)), lengths)
        return block_of, np.r_[0, np.cumsum(lengths)][block_of]

    def pick(start: int, size: int) -> ca.DM:
        rows = np.zeros((size, n_y))
        rows[np.arange(size), start + np.arange(size)] = 1.0
        return ca.DM(ca.sparsify(ca.DM(rows)))

    def held(k: int, first: int, offset: int, size: int) -> Any:
        """Interval k's step's constant part in its ``size`` entries at ``offset``: held at
        interval ``first``'s plan (absolute), or none (relative)."""
        if first == k or hold == "relative":
            return symbolic(size, 1)
        here, there = plan.start(k) + offset, plan.start(first) + offset
        return w[there : there + size] - w[here : here + size]

    v_block, v_first = firsts(move_blocks)
    s_block, s_first = firsts(slack_blocks)
    v_picks = [pick(b * NV, NV) for b in range(len(move_blocks))]
    s_picks = [pick(n_v + b * NS, NS) for b in range(len(slack_blocks))]
    sigma = pick(n_s, 1)  # the soft rows' slack (friction torques, minimum speed)
    soft = ca.repmat(sigma, NB, 1)
    S_z, c_z = symbolic(NZ, n_y), lbx[:NZ] - w[:NZ]  # z_0 is pinned to the measurement
    S_parts: list[Any] = [S_z]
    c_parts: list[Any] = [c_z]
    J_rows: list[Any] = []
    r_rows: list[Any] = []
    grad = SOFT_ROW_PENALTY * sigma.T
    A_rows: list[Any] = []
    lo_rows: list[Any] = []
    hi_rows: list[Any] = []
    # a variable within every bound of the intervals it holds
    lby: list[Any] = [-ca.inf] * n_y
    uby: list[Any] = [ca.inf] * n_y
    # the previous command is fixed: no variable moves it
    u_last, S_last, c_last = par[N_PAR:], ca.DM(NU, n_y), symbolic(NU, 1)
    for k in range(plan.horizon):
        base = plan.start(k)
        u_k, kappa_k, s_k = w[plan.u(k)], w[plan.kappa(k)], w[plan.slack(k)]
        z_next = w[plan.z_next(k)]
        z_k = w[plan.z(k)]
        out = dict(zip(STAGE_OUTPUTS, blocks(z_k, u_k, kappa_k, s_k, z_next, u_last,
                                             par[:N_PAR]), strict=True))  # fmt: skip
        E_v, E_s = v_picks[v_block[k]], s_picks[s_block[k]]
        c_v, c_s = held(k, v_first[k], NB, NV), held(k, s_first[k], NU + NK, NS)
        S_u = out["U_z"] @ S_z + out["U_v"] @ E_v
        c_u = out["U_c"] + out["U_z"] @ c_z + out["U_v"] @ c_v
        J_rows.append(out["R_z"] @ S_z + out["R_v"] @ E_v + out["R_last"] @ S_last)
        r_rows.append(out["r"] + out["R_z"] @ c_z + out["R_v"] @ c_v + out["R_last"] @ c_last)
        grad += S_z.T @ out["grad_z"] + E_v.T @ out["grad_v"] + E_s.T @ out["grad_s"]
        # the envelopes, then the friction torques' bounds (each side a row, softened by the
        # torque slack), on this interval
        e_lin = out["e"] + out["E_z"] @ c_z + out["E_s"] @ c_s
        friction, S_friction = u_k[:NB] + c_u[:NB], S_u[:NB, :]
        A_rows += [out["E_z"] @ S_z + out["E_s"] @ E_s, S_friction + soft,
                   S_friction - soft]  # fmt: skip
        lo_rows += [env_lo - e_lin, lbx[base : base + NB] - friction, -ca.DM.inf(NB)]
        hi_rows += [env_hi - e_lin, ca.DM.inf(NB), ubx[base : base + NB] - friction]
        for start, offset, size, c in ((v_block[k] * NV, NB, NV, c_v),
                                       (n_v + s_block[k] * NS, NU + NK, NS, c_s)):  # fmt: skip
            at = w[base + offset : base + offset + size] + c
            for i in range(size):
                lby[start + i] = ca.fmax(lby[start + i], lbx[base + offset + i] - at[i])
                uby[start + i] = ca.fmin(uby[start + i], ubx[base + offset + i] - at[i])
        S_next = out["A"] @ S_z + out["B"] @ E_v
        c_next = out["a"] + out["A"] @ c_z + out["B"] @ c_v
        # the car's minimum speed on the next state (its other bounds are infinite), softened
        # by sigma too
        A_rows.append(S_next[0, :] + sigma)
        lo_rows.append(lbx[plan.z_next(k).start] - z_next[0] - c_next[0])
        hi_rows.append(ca.DM.inf())
        # the plan's step: the torques, the slips, slacks, state
        S_parts += [S_u, E_v[SLIPS, :], E_s, S_next]
        c_parts += [c_u, c_v[SLIPS], c_s, c_next]
        S_z, c_z, u_last, S_last, c_last = S_next, c_next, u_k, S_u, c_u
    lby[n_s], uby[n_s] = 0.0, ca.inf
    if slip_step_limit is not None:  # each move block's slips
        radius = slip_step_limit / KAPPA_SCALE
        for i in (b * NV + j for b in range(len(move_blocks)) for j in range(NV)[SLIPS]):
            lby[i], uby[i] = ca.fmax(lby[i], -radius), ca.fmin(uby[i], radius)
    J, r_all = ca.vertcat(*J_rows), ca.vertcat(*r_rows)
    curvature = np.r_[np.full(n_v, regularization), np.full(n_y - n_v, SLACK_CURVATURE)]
    H = 2 * (J.T @ J) + ca.DM(np.diag(curvature))
    g = 2 * (J.T @ r_all) + grad
    c_all, lo, hi = ca.vertcat(*c_parts), ca.vertcat(*lo_rows), ca.vertcat(*hi_rows)
    # NaN anywhere in the data (a plan outside the model's domain) fails the step before DAQP
    nans = sum(nan_count(v) for v in (g, c_all, lo, hi))
    return RtiQP(H, g, ca.vertcat(*A_rows), lo, hi, ca.vertcat(*lby), ca.vertcat(*uby),
                 ca.vertcat(*S_parts), c_all, nans)  # fmt: skip


def condensed_data(ocp: OCP, tu: NMPCTuning, symbolic: Any) -> ca.Function:
    """``nmpc_condensed_qp``: (plan, par, lbx, ubx) -> the fields of :class:`RtiQP` for
    ``ocp`` with ``tu``'s move and slack blocks, the condensing ``symbolic`` (ca.SX or ca.MX)
    around one called stage-blocks Function."""
    blocks = stage_blocks(
        lambda z, u, kappa, s, u_last, p: stage_terms(tu, ocp.point, z, u, kappa, s, u_last,
                                                      *(p[i] for i in range(N_PAR))),
        ocp.step, Z_SCALE, KAPPA_SCALE,
    )  # fmt: skip
    w, par = symbolic.sym("w", ocp.w.sparsity()), symbolic.sym("p", ocp.par.sparsity())
    lbx, ubx = symbolic.sym("lbx", w.numel()), symbolic.sym("ubx", w.numel())
    qp = condensed_qp(blocks, w, par, lbx, ubx, tu.blocks("move_blocks"),
                      tu.blocks("slack_blocks"), envelope_bounds(tu), tu.rti_regularization,
                      tu.slip_step_limit, tu.block_hold)  # fmt: skip
    return ca.Function("nmpc_condensed_qp", [w, par, lbx, ubx], list(qp),
                       ["w", "p", "lbx", "ubx"], list(RtiQP._fields))  # fmt: skip


def build(ocp: OCP, tu: NMPCTuning) -> QPForm:
    """The condensed QP of ``ocp`` with ``tu``'s move and slack blocks, by DAQP
    (``qp_max_iter``: its iteration limit)."""
    # the condensing in SX, scalar by scalar: each product and sum only over the nonzeros it
    # has, in straight-line C (as MX, its sparse matrix operations cost ~10 instructions per
    # multiply-add in CasADi's generic routines, and every sum of two sparsity patterns a
    # projection); the stage blocks stay one called Function, not inlined per interval. Its
    # size grows with the square of the variables: beyond SX_CONDENSING_LIMIT, MX
    data = condensed_data(ocp, tu, ca.SX)
    if data.n_instructions() > SX_CONDENSING_LIMIT:
        data = condensed_data(ocp, tu, ca.MX)

    # compiled where the Python SQP needs it (rti_iterations > 1, the tests): the real-time
    # iteration runs the compiled step, which has these data inside
    @functools.cache
    def fast() -> ca.Function:
        return compiled(data, "-O0")  # as the condensed step (controllers.nmpc.controller)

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
    # the least-distance problem's variables from the last move block to the first, the slacks
    # and the soft rows' slack last: each row's nonzeros a trailing run (controllers.nmpc.qp_ldp)
    n_moves = len(tu.blocks("move_blocks"))
    order = [b * NV + i for b in reversed(range(n_moves)) for i in range(NV)]
    order += list(range(n_moves * NV, data.sparsity_out(0).size1()))
    # measured: DAQP warm started from the previous multipliers' active set returned results
    # missing the KKT conditions by 3e3 to 1e34 in the last seconds of straight-line stops
    # (slip_step_limit 0.02, mu 0.3), where the same QP from an empty working set solves
    return QPForm("condensed", "daqp", data, sparsity, of, at, options, restart=True,
                  project=exact_friction_torques(ocp), cold_retry=True,
                  ldp_order=tuple(order))  # fmt: skip


def exact_friction_torques(ocp: OCP) -> ca.Function:
    """``nmpc_exact_friction_torques``: (plan, par) -> the plan with each interval's wheel
    torques those its wheel equations give at its state and slips, where the QP's step gave
    their linearisation (the equations are linear in the friction torques with the identity as
    Jacobian: one correction by the residual is exact), the motor's share cut where a front
    wheel's torque is less than half the motor's (its friction torque would be negative).

    The linearisation is the tangent of the tyre's force at the previous plan's slip: from a
    wheel rolling freely to its peak slip it overstates the torque threefold and more
    (measured on mu 0.3 at 9 m/s^2: 1142 N m planned for a rear wheel whose peak carries about
    440), which the wheel then locks on; the re-evaluated plan asks each wheel for what its
    planned slip carries, so the torques stay inside the friction envelope the slip bounds
    give."""
    plan = ocp.layout
    w, par = ca.MX.sym("w", plan.size), ca.MX.sym("p", ocp.par.sparsity())
    scale = ca.DM(plan.z_scale)
    parts = [w[: plan.nx]]
    for k in range(plan.horizon):
        z_k = w[plan.z(k)] * scale
        u_k, kappa_k = w[plan.u(k)], w[plan.kappa(k)] * KAPPA_SCALE
        residual = ocp.point(z_k, u_k, kappa_k, par[0], par[4])[0]
        wheel = ca.mtimes(ca.DM(WHEEL_TORQUES), u_k) - residual  # each wheel's torque [kN m]
        motor = ca.fmax(ca.fmin(u_k[NB], 2 * ca.fmin(wheel[0], wheel[1])), 0.0)
        friction = wheel - ca.mtimes(ca.DM(WHEEL_TORQUES[:, NB]), motor)
        parts += [friction, motor, w[plan.kappa(k).start : plan.start(k) + plan.per]]
    return ca.Function("nmpc_exact_friction_torques", [w, par], [ca.vertcat(*parts)],
                       ["w", "p"], ["w_exact"])  # fmt: skip
