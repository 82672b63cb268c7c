"""The SDRE step as CasADi expressions: one source for the Python controller and generated C.

Three pieces, each an SX Function, and their composition (:class:`SDRELaw`):

- ``point(z, u_prev, kappa_prev, delta, mu, r_des, charge_limit)`` -> A, B (per torque unit),
  w, the diagonals q, r of the augmented weights Q + W_z(z), R + W_u(u) (eqs 35-37), the motor
  torque limit and the operating point's wheel slips (``slip_newton_steps`` Newton steps from
  the previous sample's);
- ``law(A, B, w, q, r, limit, P, z, decel, r_des, beta_des)`` -> torques [N m], the number of
  clipped inputs, the steady target's v and r, and the closed-loop matrix A - B K;
- ``step(z, u_prev, kappa_prev, P_prev, delta, mu, decel, r_des, beta_des, charge_limit)`` ->
  torques, P, kappa, the ARE residual, clipped, target v and r, A - B K: point,
  ``kleinman_iterations`` Newton-Kleinman steps from P_prev
  (:func:`controllers.riccati.kleinman_expression`), law.

The steady target's bounds are met by an active set with a fixed number of passes (one per
input and one more), each a solve of one fixed-size KKT system in which a fixed input's row and
column are replaced by the identity and the constraint block carries -eps I, so the system is
regular whatever is fixed (all five inputs at a bound leaves five equations on four states: they
are then met in the weighted least-squares sense). A pass that fixes nothing repeats the previous
solution, so the fixed count equals an active-set loop that stops when nothing changes.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import casadi as ca
import numpy as np

from controllers.riccati import kleinman_expression
from models.build import CarModel
from models.layout import WHEEL_TORQUES, Input, Reduced
from models.limits import friction_torque_capacity, motor_torque_limit
from models.sdc import sdc_function

KKT_REGULARISATION = 1e-12  # the -eps I block, relative to trace(S): keeps the KKT regular
LATERAL_REGULARISATION = 1e-6  # on the lateral states of the target, where Q may be zero


class SDRELaw(NamedTuple):
    point: ca.Function
    law: ca.Function
    step: ca.Function


def _penalty(rho: float, sigma: float, h: ca.SX) -> ca.SX:
    """Eq (36)-(37)'s barrier rho / (h^2 + sigma^2), h the distance to the bound (>= 0)."""
    return rho / (ca.fmax(h, 0.0) ** 2 + sigma**2) if rho > 0 else ca.SX(0)


def base_weights(tuning) -> tuple[np.ndarray, np.ndarray]:
    """Diagonals of Q (per SI state: Q's r, phi, dphi weights act in ``angle_unit``) and R."""
    angle = math.pi / 180.0 if tuning.angle_unit == "deg" else 1.0
    scale = np.array([1.0, 1.0, angle, angle, angle])  # z_SI = scale * z_tuning
    return np.asarray(tuning.Q) / scale**2, np.asarray(tuning.R, dtype=float)


def front_friction_limit(motor_limit, capacity):
    """The motor's torque limit [N m] within the front axle's friction as well: each front
    wheel carries half the motor's torque (:data:`models.layout.WHEEL_TORQUES`), so the axle
    takes twice the smaller of the two front wheels' friction-ellipse capacities
    (``capacity`` in Wheel order, [N m])."""
    return ca.fmin(motor_limit, 2.0 * ca.fmin(capacity[0], capacity[1]))


def _point_expressions(
    car: CarModel, tuning, z, u_prev, kappa_prev, delta, mu, r_des, charge_limit
):
    unit = tuning.torque_unit
    sdc = sdc_function(car.vehicle, tuning.slip_newton_steps)
    A, B, w, Fz, Fy, kappa = sdc(z, u_prev, delta, mu, kappa_prev)
    omega = z[Reduced.u_f] / car.params.vehicle.R
    limit = motor_torque_limit(omega, car.powertrain.regen_limit(omega), charge_limit)
    capacity = friction_torque_capacity(car.params.vehicle.R, mu, Fz, Fy)
    if tuning.motor_boundary == "front_friction":
        limit = front_friction_limit(limit, capacity)
    q_base, r_base = base_weights(tuning)
    r = ca.SX(r_base)
    mp, tp = tuning.motor_penalty, tuning.tyre_penalty
    r[Input.M_rb] += _penalty(mp.rho, mp.sigma, (limit - u_prev[Input.M_rb]) / unit)
    margin = (capacity - ca.mtimes(ca.DM(WHEEL_TORQUES), u_prev)) / unit
    for i in range(4):
        r[i] += _penalty(tp.rho, tp.sigma, margin[i])
    r[Input.M_rb] += _penalty(tp.rho, tp.sigma, ca.fmin(margin[0], margin[1]))
    q = ca.SX(q_base)
    yp, sp = tuning.yaw_penalty, tuning.sideslip_penalty
    yaw_margin = tuning.yaw_error_bound - ca.fabs(z[Reduced.r] - r_des)
    q[Reduced.r] += _penalty(yp.rho, yp.sigma, yaw_margin)
    v_bound = math.tan(math.radians(tuning.sideslip_bound_deg)) * z[Reduced.u_f]
    q[Reduced.v] += _penalty(sp.rho, sp.sigma, v_bound - ca.fabs(z[Reduced.v]))
    return A, B * unit, w, q, r, limit, kappa


def steady_target_expression(A, B, w, q, r, z, z_des, decel, upper) -> tuple[ca.SX, ca.SX]:
    """Steady target (z_s, u_s): min (z_s - z_des)' diag(q) (z_s - z_des) + u_s' diag(r) u_s
    subject to A z_s + B u_s + w = [-decel, 0, 0, 0, 0] at the current speed and
    0 <= u_s <= upper. The weights are diagonal, so each KKT solve is its Schur complement
    G D^-1 G' + eps I (5 x 5, positive definite: a Cholesky factor and two triangular solves).
    The measured effect of the regularisations on the paper study is below 0.1 % (issue 7)."""
    n_x, n_u = Reduced.size() - 1, Input.size()
    G = ca.horzcat(A[:, 1:], B)
    c = -w - A[:, Reduced.u_f] * z[Reduced.u_f]
    c[Reduced.u_f] -= decel
    d = ca.vertcat(q[1:] + LATERAL_REGULARISATION, r)
    y_des = ca.vertcat(z_des[1:], ca.DM.zeros(n_u))
    fixed, value = ca.SX.zeros(n_u), ca.SX.zeros(n_u)
    y = y_des
    for _ in range(n_u + 1):
        free = ca.vertcat(ca.DM.ones(n_x), 1 - fixed)
        d_f = d * free + (1 - free)  # a fixed input's row: y_i = value_i
        G_f = G * ca.repmat(free.T, G.shape[0], 1)
        c_f = c - ca.mtimes(B, fixed * value)
        top = ca.vertcat(d[:n_x] * y_des[:n_x], fixed * value)
        S = ca.mtimes(G_f / ca.repmat(d_f.T, G.shape[0], 1), G_f.T)
        eps = KKT_REGULARISATION * ca.trace(S)  # relative: S spans 1/d from 1 to 1e6
        U = ca.chol(S + eps * ca.DM.eye(G.shape[0]))
        lam = ca.solve(U, ca.solve(U.T, ca.mtimes(G_f, top / d_f) - c_f))
        y = (top - ca.mtimes(G_f.T, lam)) / d_f
        u_s = y[n_x:]
        low = (1 - fixed) * (u_s < 0.0)
        high = (1 - fixed) * (u_s > upper)
        value = fixed * value + high * upper
        fixed = fixed + low + high
    z_s = ca.vertcat(z[Reduced.u_f], y[:n_x])
    return z_s, y[n_x:]


def _desired_state(car: CarModel, tuning, u_f, r_des, beta_des) -> ca.SX:
    """z_des = [u_f, v_des, r_des, phi_des, 0] (see :mod:`controllers.sdre`)."""
    v = car.params.vehicle
    v_des = u_f * ca.tan(beta_des) if tuning.sideslip_reference == "steady" else ca.SX(0)
    phi_des = ca.SX(0)
    if tuning.roll_reference == "steady":
        stiffness = v.c_phi1 + v.c_phi2 - v.m * v.g * v.h_roll
        stiffness -= (v.m * v.h_roll**2 + v.I_y - v.I_z) * r_des**2
        phi_des = -v.m * v.h_roll * u_f * r_des / stiffness
    return ca.vertcat(u_f, v_des, r_des, phi_des, 0.0)


def _law_expressions(car: CarModel, tuning, point, P, z, reference):
    """The law's outputs at an operating point (A, B, w, q, r, limit) and Riccati solution P."""
    A, B, w, q, r, limit = point
    decel, r_des, beta_des = reference
    unit = tuning.torque_unit
    z_des = _desired_state(car, tuning, z[Reduced.u_f], r_des, beta_des)
    upper = ca.vertcat(ca.DM.ones(4) * car.params.vehicle.max_friction_torque, limit)
    K = ca.mtimes(B.T, P) / ca.repmat(r, 1, Reduced.size())
    z_s, u_s = steady_target_expression(A, B, w, q, r, z, z_des, decel, upper / unit)
    raw = (u_s - ca.mtimes(K, z - z_s)) * unit
    torques = ca.fmin(ca.fmax(raw, 0.0), upper)
    clipped = ca.sum1(ca.fabs(torques - raw) > 1e-9 * unit)
    return torques, clipped, z_s[Reduced.v], z_s[Reduced.r], A - ca.mtimes(B, K)


def sdre_law(car: CarModel, tuning) -> SDRELaw:
    """The three SX Functions of the SDRE step for ``tuning`` (an :class:`SDRETuning`)."""
    n, m = Reduced.size(), Input.size()
    z, u_prev = ca.SX.sym("z", n), ca.SX.sym("u_prev", m)
    kappa_prev = ca.SX.sym("kappa_prev", 4)
    delta, mu, r_des = ca.SX.sym("delta"), ca.SX.sym("mu"), ca.SX.sym("r_des")
    decel, beta_des, charge = ca.SX.sym("decel"), ca.SX.sym("beta_des"), ca.SX.sym("charge_limit")
    reference = [decel, r_des, beta_des]
    reference_names = ["decel", "r_des", "beta_des"]
    *point_out, kappa = _point_expressions(
        car, tuning, z, u_prev, kappa_prev, delta, mu, r_des, charge
    )
    point_names = ["A", "B", "w", "q", "r", "limit"]
    point = ca.Function(
        "sdre_point",
        [z, u_prev, kappa_prev, delta, mu, r_des, charge],
        [*point_out, kappa],
        ["z", "u_prev", "kappa_prev", "delta", "mu", "r_des", "charge_limit"],
        [*point_names, "kappa"],
    )
    symbols = [ca.SX.sym(k, *point.size_out(i)) for i, k in enumerate(point_names)]
    P = ca.SX.sym("P", n, n)
    law_names = ["torques", "clipped", "target_v", "target_r", "A_cl"]
    law = ca.Function(
        "sdre_law",
        [*symbols, P, z, *reference],
        list(_law_expressions(car, tuning, symbols, P, z, reference)),
        [*point_names, "P", "z", *reference_names],
        law_names,
    )
    A, B, _, q, r, _ = point_out
    P_prev = ca.SX.sym("P_prev", n, n)
    P_new, residual = kleinman_expression(A, B, ca.diag(q), r, P_prev, tuning.kleinman_iterations)
    out = _law_expressions(car, tuning, point_out, P_new, z, reference)
    step = ca.Function(
        "sdre_step",
        [z, u_prev, kappa_prev, P_prev, delta, mu, *reference, charge],
        [out[0], P_new, kappa, residual, *out[1:]],
        ["z", "u_prev", "kappa_prev", "P_prev", "delta", "mu", *reference_names, "charge_limit"],
        [law_names[0], "P", "kappa", "residual", *law_names[1:]],
    )
    return SDRELaw(point, law, step)
