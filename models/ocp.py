"""The optimal-control problem's stage functions on the shared reduced model: what the NMPC and
the clairvoyant energy bound both build their problems from (torques in kN m)."""

from __future__ import annotations

import casadi as ca

from models.build import CarModel
from models.integration import rk4_step
from models.layout import Input, Reduced
from models.limits import KN


def stage_functions(car: CarModel, dt: float) -> tuple[ca.Function, ca.Function]:
    """The optimal-control problem's building blocks on the shared reduced model, torques u in
    kN m: ``step(z, kappa, delta, mu)`` -> z after ``dt`` (RK4, slips held) and
    ``point(z, u, kappa, delta, mu)`` -> (quasi-static wheel residuals [kN m], du_f/dt,
    electrical power of the motor [W], > 0 into the battery while braking)."""
    p = car.params.vehicle
    z, u = ca.SX.sym("z", Reduced.size()), ca.SX.sym("u", Input.size())
    kappa, delta, mu = ca.SX.sym("kappa", 4), ca.SX.sym("delta"), ca.SX.sym("mu")
    step = rk4_step(car.reduced.from_slips, dt)
    du = car.reduced.from_slips(z, kappa, delta, mu)[Reduced.u_f]
    forces = car.vehicle.tyre_forces(z, kappa, delta, mu)
    torques = car.vehicle.wheel_torques(u * KN)
    quasi_static = (p.R * forces.Fx + torques + p.I_w * du / p.R) / KN
    power = car.powertrain.motor_power(u[Input.M_rb] * KN, z[Reduced.u_f] / p.R)
    point = ca.Function("nmpc_point", [z, u, kappa, delta, mu], [quasi_static, du, power])
    return step, point
