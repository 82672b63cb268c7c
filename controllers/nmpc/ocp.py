"""The NMPC's optimal-control problem on the shared reduced model, as CasADi expressions.

Multiple shooting over N intervals of ``dt`` (:class:`controllers.nmpc.layout.PlanLayout`), on
one of two predictions (the tuning's ``prediction``):

- ``quasi_static``: z_{k+1} = RK4 of :func:`models.reduced.reduced_functions` ``from_slips``
  with the slips held over the interval; the quasi-static wheels as equality rows,
  R F_x,i(z_k, kappa_k) + M_br,i + I_w du/R = 0 (Appendix 1), so the solver finds each wheel's
  slip, bounded by the peak slip;
- ``wheels``: x = [z, omega_i], x_{k+1} by :func:`models.ocp.wheel_stage_functions` (the wheel
  speeds' rotational dynamics, semi-implicit), the slips the states'; each wheel's slip beyond
  the pure-slip peak softened by a third slack (the friction envelope, soft: a wheel the ABS
  cycles is past its peak for tens of milliseconds, and the plan must stay feasible).

Both: the soft yaw-rate and side-slip envelopes with slacks priced by an exact (L1) penalty.
The objective is the sum of squared residuals (the Gauss-Newton Hessian of the real-time
iteration) plus the rest (the energy reward, the friction and slack prices: their gradient
only).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from controllers.nmpc.layout import KAPPA_SCALE, PlanLayout
from controllers.nmpc.tuning import NMPCTuning
from models.build import CarModel
from models.layout import Reduced
from models.ocp import stage_functions, wheel_stage_functions

N_PAR = 5  # delta, decel, r_des, v_des, mu; then u_prev [kN m]


class OCP(NamedTuple):
    """The problem over the plan ``w`` with parameters ``par``: its least-squares residuals
    ``res``, objective ``J``, rows ``G`` within ``lbg``/``ubg``; the shooting step and the
    stage point Functions (:func:`models.ocp.stage_functions`) the QP forms linearise."""

    layout: PlanLayout
    w: Any
    par: Any
    res: Any
    J: Any
    G: Any
    lbg: np.ndarray
    ubg: np.ndarray
    step: ca.Function
    point: ca.Function


def prediction_functions(car: CarModel, tu: NMPCTuning) -> tuple[ca.Function, ca.Function]:
    """The prediction of ``tu`` as one signature for either model: ``step(x, u, kappa, delta,
    mu)`` -> x_next and ``point(x, u, kappa, delta, mu)`` -> (the wheel rows, du_f/dt, motor
    power [W]), u in kN m. The wheel rows are the quasi-static residuals (= 0) or the slip
    margins (>= 0, :func:`models.ocp.wheel_stage_functions`); kappa is the quasi-static slips,
    or empty with the wheels (their slips are the state's), and each Function ignores what its
    model does not read."""
    plan = PlanLayout(1, wheels=tu.prediction == "wheels")
    x, u = ca.SX.sym("x", plan.nz), ca.SX.sym("u", plan.nu)
    kappa, delta, mu = ca.SX.sym("kappa", plan.nk), ca.SX.sym("delta"), ca.SX.sym("mu")
    if plan.wheels:
        step, point = wheel_stage_functions(car, tu.dt, tu.wheel_substeps)
        x_next, outs = step(x, u, delta, mu), point(x, u, delta, mu)
    else:
        step, point = stage_functions(car, tu.dt)
        x_next, outs = step(x, kappa, delta, mu), point(x, u, kappa, delta, mu)
    names = ["x", "u", "kappa", "delta", "mu"]
    return (ca.Function("nmpc_step", [x, u, kappa, delta, mu], [x_next], names, ["x_next"]),
            ca.Function("nmpc_point", [x, u, kappa, delta, mu], list(outs), names,
                        ["wheels", "du", "power"]))  # fmt: skip


def stage_terms(
    tu: NMPCTuning,
    point: ca.Function,
    z: Any,
    u: Any,
    kappa: Any,
    s: Any,
    u_last: Any,
    delta: Any,
    decel: Any,
    r_des: Any,
    v_des: Any,
    mu: Any,
) -> tuple[list[Any], list[Any], Any]:
    """One interval's terms of the OCP at the state z [SI], torques u and u_last [kN m], slips
    kappa [-] (none with the wheels), slacks s (MX or SX alike): its constraint rows (the wheel
    rows of :func:`prediction_functions`, the slip margins plus the slip slack; then the soft
    yaw-rate and side-slip envelopes, bounded by :func:`envelope_bounds`), its least-squares
    residuals (deceleration, yaw rate, lateral speed, torque rate) and the rest of its cost (the
    energy reward and the friction and slack prices, which the RTI takes by gradient only)."""
    wheels, du, power = point(z, u, kappa, delta, mu)
    yaw_err = z[Reduced.r] - r_des
    v_err = z[Reduced.v] - v_des
    slip_slack = s[2] if s.numel() > 2 else 0.0  # the wheels' slip envelope's, with the wheels
    wheels = wheels + slip_slack
    rows = [wheels, yaw_err - s[0], -yaw_err - s[0], v_err - s[1], -v_err - s[1]]
    residuals = [
        np.sqrt(tu.dt * tu.w_decel) * (du + decel),
        np.sqrt(tu.dt * tu.w_yaw) * yaw_err,
        np.sqrt(tu.dt * tu.w_sideslip) * v_err,
        np.sqrt(tu.w_rate) * (u - u_last),
    ]
    prices = tu.w_slack * (s[0] + s[1]) + tu.w_slip * slip_slack
    rest = tu.dt * (-tu.w_energy * power / 1e4 + tu.w_friction * ca.sum1(u[:4]) + prices)
    return rows, residuals, rest


def envelope_bounds(tu: NMPCTuning) -> tuple[list[float], list[float]]:
    """Lower and upper bounds of :func:`stage_terms`' rows: the quasi-static wheel residuals = 0
    or the wheels' softened slip margins >= 0, each envelope row <= its bound (the slack makes
    it soft)."""
    wheels = [0.0] * 4 if tu.prediction == "quasi_static" else [ca.inf] * 4
    lower = [0.0] * 4 + [-ca.inf] * 4
    upper = wheels + [tu.yaw_error_bound] * 2 + [tu.sideslip_bound] * 2
    return lower, upper


def build_ocp(car: CarModel, tu: NMPCTuning, lifted: bool = False) -> OCP:
    """The OCP of ``tu`` on ``car``; ``lifted``: the previous torques are states and each
    stage's dynamics rows come before its other rows (HPIPM's block-diagonal Hessian per
    stage, :mod:`controllers.nmpc.qp_lifted`)."""
    step, point = prediction_functions(car, tu)
    plan = PlanLayout(tu.horizon, lifted, wheels=tu.prediction == "wheels")
    nz, nx = plan.nz, plan.nx
    w = ca.MX.sym("w", plan.size)
    par = ca.MX.sym("p", N_PAR + plan.nu)  # delta, decel, r_des, v_des, mu, u_prev
    delta, decel, r_des, v_des, mu = (par[i] for i in range(N_PAR))
    scale = ca.DM(plan.z_scale)
    residuals: list[Any] = []
    rest: Any = 0.0
    # x_0 is pinned by its bounds (lbx = ubx); a second, equal row would make the QP's
    # active constraints dependent
    g: list[Any] = []
    lbg: list[float] = []
    ubg: list[float] = []
    z_k = w[:nz] * scale
    u_last = w[nz:nx] if lifted else par[N_PAR:]
    lb_rows, ub_rows = envelope_bounds(tu)  # every interval's
    for k in range(tu.horizon):
        u_k = w[plan.u(k)]
        kappa_k = w[plan.kappa(k)] * KAPPA_SCALE
        s_k = w[plan.slack(k)]
        z_next = w[plan.z_next(k)] * scale
        rows, stage_residuals, stage_rest = stage_terms(
            tu, point, z_k, u_k, kappa_k, s_k, u_last, delta, decel, r_des, v_des, mu
        )
        residuals += stage_residuals
        rest += stage_rest
        dynamics = [z_next - step(z_k, u_k, kappa_k, delta, mu)]
        u_last = u_k
        if lifted:
            u_last = w[plan.lifted_u(k)]
            dynamics.append(u_last - u_k)
        stage = [(rows, lb_rows, ub_rows), (dynamics, [0.0] * nx, [0.0] * nx)]
        for rows_k, lb_k, ub_k in reversed(stage) if lifted else stage:
            g += rows_k
            lbg += lb_k
            ubg += ub_k
        z_k = z_next
    res, G = ca.vertcat(*residuals), ca.vertcat(*g)
    J = ca.sumsqr(res) + rest
    return OCP(plan, w, par, res, J, G, np.array(lbg), np.array(ubg), step, point)
