"""The two-stage step as CasADi Functions: demand (upper level + wheel limits) and allocation.

- ``demand(z, u_prev, delta, mu, decel, r_des, beta_des, charge_limit)`` -> the braking force
  F [kN], the LQR yaw moment M_z [kN m] (gains interpolated linearly in speed on the grid,
  clamped at its ends, M_z bounded), the motor limit [kN m] and each wheel's braking capacity
  [kN m] beside its lateral force (loads and forces at the quasi-static slips of u_prev);
- ``allocation(F, M_z, motor_limit, capacity)`` -> x [kN m]: the two QPs of
  :mod:`controllers.allocation` (tracking, then regeneration at the achieved demand, the latter
  in the null space of the demand rows), each by CasADi's active-set ``qrqp`` or DAQP's dual
  active set (both CasADi conics, generated into the step's C);
- ``step``: both, in N m; the code ``workbench codegen two_stage`` emits.
"""

from __future__ import annotations

from typing import NamedTuple

import casadi as ca
import numpy as np
from scipy.linalg import null_space

from controllers.allocation import FRICTION, demand_rows
from controllers.base import braking_force_demand
from models.build import CarModel
from models.layout import WHEEL_TORQUES, Input, Reduced
from models.limits import KN, friction_torque_capacity, motor_torque_limit
from models.smooth import Expr

QP_OPTIONS = {
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False,
             "error_on_fail": False},
    "daqp": {"error_on_fail": False},
}  # fmt: skip
ROW_TOLERANCE = {"qrqp": 0.0, "daqp": 1e-5}  # 10x DAQP's default primal_tol [kN m]


class TwoStageLaw(NamedTuple):
    demand: ca.Function
    allocation: ca.Function
    step: ca.Function


def interpolated_gain(speed: ca.SX, grid: np.ndarray, gains: np.ndarray) -> Expr:
    """Row k of ``gains`` at grid[k], linear in between, constant beyond the ends."""
    K = ca.DM(gains[0])
    for i in range(len(grid) - 1):
        slope = (gains[i + 1] - gains[i]) / (grid[i + 1] - grid[i])
        K = K + ca.DM(slope) * (ca.fmin(ca.fmax(speed, grid[i]), grid[i + 1]) - grid[i])
    return K


def _demand(car: CarModel, tuning, grid: np.ndarray, gains: np.ndarray) -> ca.Function:
    p = car.params.vehicle
    z, u_prev = ca.SX.sym("z", Reduced.size()), ca.SX.sym("u_prev", Input.size())
    delta, mu, decel = ca.SX.sym("delta"), ca.SX.sym("mu"), ca.SX.sym("decel")
    r_des, beta_des, charge = ca.SX.sym("r_des"), ca.SX.sym("beta_des"), ca.SX.sym("charge_limit")
    speed = z[Reduced.u_f]
    error = ca.vertcat(ca.atan2(z[Reduced.v], speed) - beta_des, z[Reduced.r] - r_des)
    M_z = -ca.dot(interpolated_gain(speed, grid, gains), error)
    M_z = ca.fmin(ca.fmax(M_z, -tuning.max_yaw_moment), tuning.max_yaw_moment)
    forces = car.vehicle.tyre_forces(z, car.reduced.slips(z, u_prev, delta, mu), delta, mu)
    map_limit = car.powertrain.regen_limit(speed / p.R)
    limit = motor_torque_limit(speed / p.R, map_limit, charge) / KN
    # a utilisation limit eta < 1 keeps each tyre's combined force within eta mu Fz: the
    # braking takes only what leaves (1 - eta) mu Fz of lateral headroom (1: the whole circle)
    reach = mu * tuning.utilisation_limit if tuning.utilisation_limit < 1.0 else mu
    capacity = friction_torque_capacity(p.R, reach, forces.Fz, forces.Fy) / KN
    force = braking_force_demand(car, decel) / KN
    return ca.Function(
        "two_stage_demand",
        [z, u_prev, delta, mu, decel, r_des, beta_des, charge],
        [force, M_z, limit, capacity],
        ["z", "u_prev", "delta", "mu", "decel", "r_des", "beta_des", "charge_limit"],
        ["F", "M_z", "motor_limit", "capacity"],
    )


def _allocation(
    car: CarModel, tuning, eps_tracking: float, eps_split: float, qp_solver: str
) -> ca.Function:
    p = car.params.vehicle
    n = Input.size()
    D = demand_rows(p.R, p.l)
    W = np.diag([tuning.w_F, tuning.w_M])
    F, M_z, limit = ca.MX.sym("F"), ca.MX.sym("M_z"), ca.MX.sym("motor_limit")
    capacity = ca.MX.sym("capacity", 4)
    lbx = ca.DM.zeros(n)
    ubx = ca.vertcat(ca.DM.inf(4), ca.fmax(limit, 0.0))
    cap = ca.fmax(capacity, 0.0)
    H1 = ca.DM(2.0 * (D.T @ W @ D + eps_tracking * np.eye(n)))
    A1 = ca.DM(WHEEL_TORQUES)
    tracking = ca.conic("tracking_qp", qp_solver, {"h": H1.sparsity(), "a": A1.sparsity()},
                        QP_OPTIONS[qp_solver])  # fmt: skip
    g1 = -2.0 * ca.mtimes(ca.DM(D.T @ W), ca.vertcat(F, M_z))
    x1 = tracking(h=H1, g=g1, a=A1, lba=-ca.DM.inf(4), uba=cap, lbx=lbx, ubx=ubx)["x"]
    if qp_solver == "daqp":
        # DAQP's result meets its bounds to its tolerance only (measured: 1.6e-6 below a zero
        # bound, which left the second QP infeasible and DAQP's iterate braking with no
        # demand): held within them, the second QP keeps x1 feasible; qrqp's are exact
        x1 = ca.fmin(ca.fmax(x1, lbx), ubx)
    # regeneration at the achieved demand, x = x1 + N y with N a basis of D's null space: the
    # demand rows hold by construction, so the active set has no dependent equality rows
    # (with equality rows qrqp fails where force and yaw moment come from the same wheels)
    basis = null_space(D)
    friction = np.diag(FRICTION)
    H2 = ca.DM(2.0 * eps_split * basis.T @ friction @ basis)
    A2 = ca.DM(np.vstack([basis, WHEEL_TORQUES @ basis]))
    regen = ca.conic("regen_qp", qp_solver, {"h": H2.sparsity(), "a": A2.sparsity()},
                     QP_OPTIONS[qp_solver])  # fmt: skip
    g2 = ca.mtimes(ca.DM(basis.T), ca.DM(FRICTION) + 2.0 * eps_split * ca.mtimes(friction, x1))
    # and its capacity rows to its tolerance: widened by that much for DAQP
    slack = ROW_TOLERANCE[qp_solver]
    lba = ca.vertcat(lbx - x1, -ca.DM.inf(4))
    uba = ca.vertcat(ubx - x1, cap - ca.mtimes(ca.DM(WHEEL_TORQUES), x1) + slack)
    y = regen(h=H2, g=g2, a=A2, lba=lba, uba=uba)["x"]
    x2 = x1 + ca.mtimes(ca.DM(basis), y)
    return ca.Function(
        "two_stage_allocation",
        [F, M_z, limit, capacity],
        [ca.fmax(x2, 0.0)],
        ["F", "M_z", "motor_limit", "capacity"],
        ["x"],
    )


def two_stage_law(
    car: CarModel, tuning, grid: np.ndarray, gains: np.ndarray, eps_tracking: float,
    eps_split: float, qp_solver: str = "qrqp"
) -> TwoStageLaw:  # fmt: skip
    """The Functions for ``tuning`` (a :class:`TwoStageTuning`) and the LQR gains on ``grid``,
    the allocation's QPs by the CasADi conic ``qp_solver`` (qrqp or daqp)."""
    demand = _demand(car, tuning, grid, gains)
    allocation = _allocation(car, tuning, eps_tracking, eps_split, qp_solver)
    args = [ca.MX.sym(demand.name_in(i), demand.sparsity_in(i)) for i in range(demand.n_in())]
    F, M_z, limit, capacity = demand(*args)
    x = allocation(F, M_z, limit, capacity)
    step = ca.Function(
        "two_stage_step",
        args,
        [x * KN, M_z * KN],
        [demand.name_in(i) for i in range(demand.n_in())],
        ["torques", "M_z"],
    )
    return TwoStageLaw(demand, allocation, step)
