"""``nmpc_prepare``: one sample's bounds, parameters and initial guess, from the measured
state, the reference and the previous plan."""

from __future__ import annotations

import casadi as ca

from controllers.nmpc.layout import KAPPA_SCALE, PlanLayout
from models.build import CarModel
from models.layout import Reduced
from models.limits import KN, motor_torque_limit

INPUTS = ["z", "delta", "decel", "r_des", "beta_des", "charge_limit", "mu", "u_prev", "x_prev",
          "initialised"]  # fmt: skip
OUTPUTS = ["x0", "x0_rti", "lbx", "ubx", "par", "limit"]


def inputs(plan: PlanLayout) -> list[str]:
    """``nmpc_prepare``'s inputs for ``plan``: with the wheels in the prediction, the measured
    wheel speeds ``omega`` after ``z``."""
    return [INPUTS[0], "omega", *INPUTS[1:]] if plan.wheels else INPUTS


def prepare_function(car: CarModel, plan: PlanLayout) -> ca.Function:
    """``nmpc_prepare`` of ``plan`` on ``car``.

    The guess is the previous plan shifted one interval (z_1 becomes z_0, the last interval
    repeated) or, before the first solve, the measured state held with zero inputs; x0 is it
    within the bounds with the measured z_0 (ipopt's start), x0_rti keeps the predicted z_0
    (the real-time iteration linearises there; the measurement enters through the bounds).
    Bounds: 0 <= torques, friction torques <= the vehicle's ``max_friction_torque``, the
    motor's limit (its map and the battery's charge-power limit) on M_rb, each slip decision
    within the pure-slip peak slip of the friction the car knows, the car's minimum speed.
    With the wheels, the state is z and the measured wheel speeds ``omega`` [rad/s]."""
    nx, nu, nk, ns, per, N = plan.nx, plan.nu, plan.nk, plan.ns, plan.per, plan.horizon
    nz = plan.nz
    z, u_prev = ca.SX.sym("z", 5), ca.SX.sym("u_prev", nu)
    omega = ca.SX.sym("omega", nz - 5)
    delta, decel, r_des = ca.SX.sym("delta"), ca.SX.sym("decel"), ca.SX.sym("r_des")
    beta_des, charge, mu = ca.SX.sym("beta_des"), ca.SX.sym("charge_limit"), ca.SX.sym("mu")
    x_prev, initialised = ca.SX.sym("x_prev", plan.size), ca.SX.sym("initialised")
    u_f = z[Reduced.u_f]
    omega_motor = u_f / car.params.vehicle.R
    limit = motor_torque_limit(omega_motor, car.powertrain.regen_limit(omega_motor), charge)
    peak = car.vehicle.tyre.peak_slips(mu)[0] / KAPPA_SCALE
    inf = ca.DM.inf
    lo = ca.vertcat(ca.DM.zeros(nu), -peak * ca.DM.ones(nk), ca.DM.zeros(ns),
                    0.1 / plan.z_scale[0], -inf(nx - 1))  # fmt: skip  # the car keeps moving
    hi = ca.vertcat(ca.DM.ones(4) * car.params.vehicle.max_friction_torque / KN, limit / KN,
                    peak * ca.DM.ones(nk), inf(ns), inf(nx))  # fmt: skip
    # the measured state (and, lifted, the previous command)
    state = ca.vertcat(ca.vertcat(z, omega) / ca.DM(plan.z_scale), u_prev[: nx - nz] / KN)
    lbx = ca.vertcat(state, ca.repmat(lo, N, 1))
    ubx = ca.vertcat(state, ca.repmat(hi, N, 1))
    blocks = x_prev[nx:]
    shifted = ca.vertcat(blocks[per - nx : per], blocks[per:], blocks[(N - 1) * per :])
    cold = ca.vertcat(state, ca.repmat(ca.vertcat(ca.DM.zeros(per - nx), state), N, 1))
    guess = ca.if_else(initialised > 0.5, shifted, cold)
    x0 = ca.fmin(ca.fmax(guess, lbx), ubx)
    x0_rti = ca.vertcat(guess[:nx], x0[nx:])
    par = ca.vertcat(delta, decel, r_des, u_f * ca.tan(beta_des), mu, u_prev / KN)
    given = {"z": z, "omega": omega, "delta": delta, "decel": decel, "r_des": r_des,
             "beta_des": beta_des, "charge_limit": charge, "mu": mu, "u_prev": u_prev,
             "x_prev": x_prev, "initialised": initialised}  # fmt: skip
    names = inputs(plan)
    return ca.Function("nmpc_prepare", [given[n] for n in names],
                       [x0, x0_rti, lbx, ubx, par, limit], names, OUTPUTS)  # fmt: skip
