"""The NMPC's real-time iteration as one CasADi Function: the step the generated C runs and,
with an iteration budget or on the condensed QP, the step the Python controller runs too (the
same code, so the same fallbacks); the one result and the one fallback rule of every route.

One sample: prepare (bounds, parameters, the shifted plan), the Gauss-Newton QP at the shifted
plan, one QP solve (``qrqp`` warm started from the previous multipliers, or HPIPM's
interior point from its own start), then the acceptance test:
the QP's result is used only if it satisfies the QP's KKT conditions to a tolerance (primal
feasibility, stationarity, multiplier signs and complementarity; any NaN fails). A QP that the
iteration budget stopped short, or one that failed, is a **fallback**: the torques of the
shifted previous plan (before the first solve: the previous command), that plan and the
previous multipliers kept for the next sample, or, restarting, the previous command and a cold
start at the next sample; the step says so in its ``fallback`` result.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import casadi as ca
import numpy as np

from controllers.nmpc.layout import PlanLayout
from models.limits import KN

if TYPE_CHECKING:  # the forms import this module's RtiQP
    from controllers.nmpc.qp_form import QPForm

BIG = 1e9  # a bound beyond this is infinite: distances are capped at it (inf * 0 is NaN)


class RtiQP(NamedTuple):
    """One RTI step's QP in its step d: min 1/2 d'Hd + g'd s.t. lba <= A d <= uba,
    lbd <= d <= ubd; the plan's step is S d + c (``S`` None: d itself, the multiple-shooting
    QP); ``nans``: how many of the data are NaN (the plan left the model's domain)."""

    H: Any
    g: Any
    A: Any
    lba: Any
    uba: Any
    lbd: Any
    ubd: Any
    S: Any
    c: Any
    nans: Any


def kkt_residual(
    H: Any,
    grad: Any,
    A: Any,
    d: Any,
    lam_x: Any,
    lam_a: Any,
    lba: Any,
    uba: Any,
    lbd: Any,
    ubd: Any,
) -> Any:
    """The largest violation of the KKT conditions of min 1/2 d'Hd + grad'd subject to
    lba <= A d <= uba, lbd <= d <= ubd at (d, lam_x, lam_a), in CasADi's sign convention (a
    multiplier > 0 at an upper bound, < 0 at a lower one): primal infeasibility, stationarity
    H d + grad + A'lam_a + lam_x, and each multiplier times its distance to the bound it
    belongs to (which also catches a wrong sign). +inf where anything is NaN."""
    Ad = ca.mtimes(A, d)
    stationarity = ca.mtimes(H, d) + grad + ca.mtimes(A.T, lam_a) + lam_x
    parts = [ca.mmax(ca.fabs(stationarity))]
    for value, lower, upper, lam in ((Ad, lba, uba, lam_a), (d, lbd, ubd, lam_x)):
        lo, hi = ca.fmax(lower, -BIG), ca.fmin(upper, BIG)
        parts += [
            ca.mmax(ca.fmax(lo - value, 0.0)),
            ca.mmax(ca.fmax(value - hi, 0.0)),
            ca.mmax(ca.fmax(lam, 0.0) * ca.fmin(ca.fabs(hi - value), BIG)),
            ca.mmax(ca.fmax(-lam, 0.0) * ca.fmin(ca.fabs(value - lo), BIG)),
        ]
    worst = parts[0]
    for part in parts[1:]:
        worst = ca.fmax(worst, part)
    # fmax and mmax pass NaN over: count NaNs in the data and fail on any
    nans = sum(nan_count(v) for v in (d, lam_x, lam_a, stationarity, Ad))
    return ca.if_else(nans > 0, ca.inf, worst)


def nan_count(v: Any) -> Any:
    """How many entries of the SX or MX expression ``v`` are NaN (infinities are not).
    ``v != v`` is not that test: CasADi simplifies a comparison of an expression with itself
    to a constant, in SX and MX alike, so its count was always 0; a NaN alone fails
    ``v <= inf``."""
    return ca.sum1(ca.logic_not(v <= ca.inf))


def kkt_function(H_sparsity: ca.Sparsity, A_sparsity: ca.Sparsity) -> ca.Function:
    """``nmpc_kkt``: :func:`kkt_residual` as a Function of (H, A, grad, d, lam_x, lam_a, lba,
    uba, lbd, ubd) with the QP's sparsity: what the step calls (in SX, scalar by scalar over
    the nonzeros: as MX, CasADi's generic sparse products cost ~10 instructions per
    multiply-add) and what the Python RTI reports beside the C step's."""
    H, A = ca.SX.sym("H", H_sparsity), ca.SX.sym("A", A_sparsity)
    n, n_g = A_sparsity.size2(), A_sparsity.size1()
    vectors = [ca.SX.sym(name, size) for name, size in (
        ("grad", n), ("d", n), ("lam_x", n), ("lam_a", n_g), ("lba", n_g), ("uba", n_g),
        ("lbd", n), ("ubd", n))]  # fmt: skip
    grad, d, lam_x, lam_a, lba, uba, lbd, ubd = vectors
    residual = kkt_residual(H, grad, A, d, lam_x, lam_a, lba, uba, lbd, ubd)
    return ca.Function("nmpc_kkt", [H, A, *vectors], [residual])


def plan_step_function(S_sparsity: ca.Sparsity) -> ca.Function:
    """``nmpc_plan_step``: (S, d, c) -> S d + c, the plan's step from the QP's, in SX over S's
    nonzeros (as :func:`kkt_function`)."""
    S = ca.SX.sym("S", S_sparsity)
    d, c = ca.SX.sym("d", S_sparsity.size2()), ca.SX.sym("c", S_sparsity.size1())
    return ca.Function("nmpc_plan_step", [S, d, c], [ca.mtimes(S, d) + c])


class StepResult(NamedTuple):
    """One sample's result, whichever route computed it (ipopt, the Python SQP, the one-Function
    step and its C): the torques [N m], the plan and its multipliers for the next sample,
    ``initialised_next`` (1: the plan is kept), the envelopes' slacks, ``fallback`` (1: the
    solver's result was not accepted) and the KKT residual of the QP's result (0 where the
    route has none)."""

    torques: Any
    x: Any
    lam_x: Any
    lam_g: Any
    initialised_next: Any
    slack: Any
    fallback: Any
    kkt_residual: Any


def fallback_rule(initialised: Any, finite: Any, restart: bool) -> tuple[Any, Any]:
    """The one fallback rule of every route, as (apply, keep): ``apply`` the shifted previous
    plan's torques (else the previous command), ``keep`` that plan for the next sample (else the
    next sample starts cold). There is a shifted plan once ``initialised``; it is kept only if
    its model stayed ``finite``; ``restart`` (the condensed QP) applies and keeps none.
    Numbers or CasADi expressions alike."""
    if restart:
        return 0.0, 0.0
    return initialised, ca.logic_and(initialised, finite)


RESULT = ("x", "lam_a", "lam_x")  # what the step reads of a QP solver's result


def cold_retry(qp: ca.Function, kkt: ca.Function) -> ca.Function:
    """``nmpc_qp_cold_retry``: (failed, ``qp``'s inputs, its first result x, lam_a, lam_x and
    that result's KKT residual) -> that result and residual or, where ``failed``, ``qp`` solved
    again with no initial multipliers (DAQP then starts from an empty working set) and the
    residual of that result (``kkt``: :func:`kkt_function` of ``qp``'s sparsity, the step's
    own, so that its C is generated once). One branch is evaluated: the second solve and its
    KKT test cost only in the samples whose first failed."""
    inputs = [ca.MX.sym(qp.name_in(i), qp.sparsity_in(i)) for i in range(qp.n_in())]
    first = [ca.MX.sym(name, qp.sparsity_out(name)) for name in RESULT]
    first_residual = ca.MX.sym("residual")
    # none given (not MX(sparsity), which is ones): the C passes no initial multipliers
    cold = [ca.MX() if name in ("lam_x0", "lam_a0") else v
            for name, v in zip(qp.name_in(), inputs, strict=True)]  # fmt: skip
    again = qp(*cold)
    names = qp.name_out()
    d, lam_a, lam_x = (again[names.index(k)] for k in RESULT)
    H, grad, A, lba, uba, lbd, ubd = inputs[:7]
    residual = kkt(H, A, grad, d, lam_x, lam_a, lba, uba, lbd, ubd)
    arguments = [*inputs, *first, first_residual]
    retry = ca.Function("nmpc_qp_retry", arguments, [d, lam_a, lam_x, residual])
    keep = ca.Function("nmpc_qp_keep", arguments, [*first, first_residual])
    return ca.Function.if_else("nmpc_qp_cold_retry", retry, keep)


def rti_step_function(
    prepare: ca.Function,
    form: QPForm,
    qp: ca.Function,
    qp_cold: ca.Function | None,
    plan: PlanLayout,
    max_friction_torque: float,
    tolerance: float,
    cruise: tuple[np.ndarray, np.ndarray] | None = None,
) -> ca.Function:
    """``nmpc_rti_step``: prepare's arguments and the previous multipliers -> the fields of
    :class:`StepResult`. ``form``: the step's QP (:class:`controllers.nmpc.qp_form.QPForm`);
    ``qp_cold``: the QP solver of the first sample (a cold start needs many more iterations than
    a warm one: 137 against a median of 1 on the paper's scenario 2), else ``qp`` for every
    sample.

    A form that restarts (the condensed QP's) holds the previous command on a fallback and
    starts the next sample cold, instead of applying and keeping the shifted plan. Measured on
    the condensed QP's earlier form, which eliminated the slips (singular at the tyre's peak):
    the shifted plan kept slips at the peak, so its QPs kept failing and its torques were stale
    for seconds (the standard study's sine with dwell at 6.5A, move blocks 1-1-1-1-1-1-6-8, the
    slip bounds soft: 21 fallbacks in 493 samples, 276 with the slacks blocked as the moves;
    restarted, 2 in the first case); kept for today's form, whose slips are the decisions, not
    measured again.

    ``cruise``: the bound and row multipliers a cold sample starts its QP from (the working
    set of the QP at a steady cruise, which DAQP leaves where it is not the sample's), with the
    cold retry then open to that sample too; None: a cold sample starts from none."""
    args = [ca.MX.sym(prepare.name_in(i), prepare.sparsity_in(i)) for i in range(prepare.n_in())]
    named = dict(zip(prepare.name_in(), args, strict=True))
    lam_x0 = ca.MX.sym("lam_x_prev", qp.sparsity_in("lam_x0"))
    lam_g0 = ca.MX.sym("lam_g_prev", qp.sparsity_in("lam_a0"))
    x0, x0_rti, lbx, ubx, par, limit = prepare(*args)
    H, grad, A, lba, uba, lbd, ubd, S, c, nans = form.of(x0_rti, par, lbx, ubx)
    initialised = named["initialised"] > 0.5
    start_x, start_g = lam_x0, lam_g0
    if cruise is not None:
        start_x = ca.if_else(initialised, lam_x0, ca.DM(cruise[0]))
        start_g = ca.if_else(initialised, lam_g0, ca.DM(cruise[1]))
    qp_args = [H, grad, A, lba, uba, lbd, ubd, ca.MX(), start_x, start_g, ca.MX(), ca.MX()]
    if qp_cold is None:
        out = qp(*qp_args)
    else:  # one branch evaluated: the budgeted QP when warm, the full one when cold
        switch = ca.Function.if_else("nmpc_qp_switch", qp, qp_cold)
        out = switch(initialised, *qp_args)
    names = qp.name_out()
    d, lam_a, lam_x = (out[names.index(k)] for k in RESULT)
    kkt = kkt_function(qp.sparsity_in("h"), qp.sparsity_in("a"))
    residual = kkt(H, A, grad, d, lam_x, lam_a, lba, uba, lbd, ubd)
    if form.cold_retry:
        # a cold sample that started from no multipliers has nothing to retry without
        failed = residual > tolerance
        if cruise is None:
            failed = ca.logic_and(failed, initialised)
        d, lam_a, lam_x, residual = cold_retry(qp, kkt)(failed, *qp_args, d, lam_a, lam_x, residual)
    # a NaN in the QP's data (the plan left the model's domain) fails the step whatever its
    # solver returned: the residual's bound terms pass over NaN bounds
    ok = ca.logic_and(residual <= tolerance, nans == 0)
    x = x0_rti + (d if S is None else plan_step_function(S.sparsity())(S, d, c))
    if form.project is not None:
        x = form.project(x, par)
    upper = ca.vertcat(ca.DM.ones(4) * max_friction_torque, limit)
    planned = x[plan.u(0)] * KN
    apply, kept = fallback_rule(initialised, nans == 0, form.restart)
    held = ca.if_else(apply, x0[plan.u(0)] * KN, named["u_prev"])
    torques = ca.fmin(ca.fmax(ca.if_else(ok, planned, held), 0.0), upper)
    result = StepResult(
        torques,
        ca.if_else(ok, x, x0),
        ca.if_else(ok, lam_x, lam_x0),
        ca.if_else(ok, lam_a, lam_g0),
        ca.if_else(ok, 1.0, kept),
        ca.if_else(ok, x[plan.slack(0)], ca.DM.zeros(plan.ns)),
        ca.if_else(ok, 0.0, 1.0),
        residual,
    )
    return ca.Function("nmpc_rti_step", [*args, lam_x0, lam_g0], list(result),
                       [*prepare.name_in(), "lam_x_prev", "lam_g_prev"],
                       list(StepResult._fields))  # fmt: skip
