"""State-dependent coefficient (SDC) form of the reduced model (paper section 3.1, Appendix 1).

``dz/dt = A(z) z + B(z) u + w(z)`` for z = [u_f, v, r, phi, dphi] and the five torques u, built
from the shared model's expressions by the paper's numerical procedure:

- the tyre forces are factorised as F = C_1 kappa + C_2 alpha (eqs 25-30) with the coefficients
  evaluated at the current slips: kappa from the quasi-static wheels at the previous command
  ``u_prev``, alpha from z;
- with quasi-static wheels each wheel's longitudinal force is set by its torque,
  F_x,i = -(M_br,i + I_w du_f/R) / R, so its slip is kappa_i = (F_x,i - C_x2 alpha_i) / C_x1
  and the lateral force becomes F_y,i = (C_y1/C_x1) F_x,i + (C_y2 - C_y1 C_x2 / C_x1) alpha_i:
  the lateral force that braking takes away (docs/modelling.md) sits in B's v and r rows, and the
  left/right difference of F_x gives the direct yaw moment l (F_x,r - F_x,l);
- the velocity products of eqs (1)-(4) are written coefficient x state as
  :meth:`VehicleModel.chassis_rhs` documents, the mass matrix is taken at the current roll
  angle, and the wheels' inertia term (I_w du_f / R^2 per wheel) is moved to its left side;
- ``w`` holds what multiplies neither z nor u: the driver's steer angle in the front slip angle.
  ``A + w e_1^T / u_f`` absorbs it into A for a pure ``A z + B u`` form (:func:`absorb_w`).

The factorisation is exact at the operating point: A(z) z + B(z) u_prev + w = f_reduced(z, u_prev)
as long as no wheel sits at its peak slip (where the quasi-static force is capped).
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np

from models.layout import IS_FRONT, Input, Reduced
from models.reduced import quasi_static_slips
from models.smooth import smooth_abs
from models.vehicle import VehicleModel


def sdc_function(model: VehicleModel, warm_start_steps: int | None = None) -> ca.Function:
    """``sdc(z, u_prev, delta, mu) -> (A, B, w, Fz, Fy)``, one SX Function (codegen-ready).

    Fz and Fy [N, per wheel] are the loads and lateral forces at the operating point. With
    ``warm_start_steps`` the operating point's slips take that many Newton steps from a guess:
    ``sdc(z, u_prev, delta, mu, kappa_guess) -> (A, B, w, Fz, Fy, kappa)`` (a controller feeds
    each sample's kappa back as the next guess: 3 steps then cost a third of 10 cold ones).
    """
    p = model.p
    z_bar = ca.SX.sym("z", Reduced.size())
    u_prev = ca.SX.sym("u_prev", Input.size())
    delta, mu = ca.SX.sym("delta"), ca.SX.sym("mu")
    z = ca.SX.sym("z_lin", Reduced.size())  # the state that multiplies A
    u = ca.SX.sym("u_lin", Input.size())  # the input that multiplies B
    du = ca.SX.sym("du")  # du_f/dt inside the quasi-static wheel forces

    guess = None
    if warm_start_steps:
        guess = ca.SX.sym("kappa_guess", 4)
        kappa_bar = quasi_static_slips(model, z_bar, u_prev, delta, mu, warm_start_steps, guess)
    else:
        kappa_bar = quasi_static_slips(model, z_bar, u_prev, delta, mu)
    at_op = model.tyre_forces(z_bar, kappa_bar, delta, mu)
    C_x1, C_x2, C_y1, C_y2 = model.tyre.sdc_coefficients(kappa_bar, at_op.alpha, at_op.Fz, mu)

    u_d = smooth_abs(z_bar[Reduced.u_f], p.v_eps)
    alpha_lin = delta * IS_FRONT - (z[Reduced.v] + model.x_pos * z[Reduced.r]) / u_d
    Fx = -(model.wheel_torques(u) + p.I_w * du / p.R) / p.R
    Fy = (C_y1 / C_x1) * Fx + (C_y2 - C_y1 * C_x2 / C_x1) * alpha_lin
    c = IS_FRONT * ca.cos(delta) + (1 - IS_FRONT)
    s = IS_FRONT * ca.sin(delta)
    forces = replace(at_op, Fx=Fx, Fy=Fy, F_X=Fx * c - Fy * s, F_Y=Fx * s + Fy * c)

    rhs = model.chassis_rhs(z, forces, frozen=z_bar)
    M = model.mass_matrix(z_bar[Reduced.phi])
    M[:, 0] -= ca.jacobian(rhs, du)  # rhs is linear in du: move it to the left side
    acc = ca.solve(M, ca.substitute(rhs, du, 0.0))
    f_lin = ca.vertcat(acc[0], acc[1], acc[2], z[Reduced.dphi], acc[3])

    A = ca.jacobian(f_lin, z)
    B = ca.jacobian(f_lin, u)
    w = ca.substitute(f_lin, ca.vertcat(z, u), ca.DM.zeros(10))
    args, names_in = [z_bar, u_prev, delta, mu], ["z", "u_prev", "delta", "mu"]
    results, names_out = [A, B, w, at_op.Fz, at_op.Fy], ["A", "B", "w", "Fz", "Fy"]
    if guess is not None:
        args, names_in = [*args, guess], [*names_in, "kappa_guess"]
        results, names_out = [*results, kappa_bar], [*names_out, "kappa"]
    return ca.Function("sdc", args, results, names_in, names_out)


def absorb_w(A: np.ndarray, w: np.ndarray, z: np.ndarray) -> np.ndarray:
    """A with w folded into its u_f column, so that A z + B u alone reproduces the dynamics."""
    A = np.array(A, dtype=float)
    A[:, Reduced.u_f] += np.asarray(w).ravel() / z[Reduced.u_f]
    return A
