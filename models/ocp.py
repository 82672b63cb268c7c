"""The optimal-control problem's stage functions: on the shared reduced model (quasi-static wheels,
what the NMPC and the clairvoyant energy bound build their problems from) and on the body with
its wheels' rotational dynamics (the NMPC's prediction that sees a wheel lock). Torques in kN m."""

from __future__ import annotations

import casadi as ca

from models.build import CarModel
from models.integration import rk4_step, semi_implicit_step
from models.layout import BODY, WHEEL_SPEEDS, Input, Reduced, State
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


# the state of the wheel prediction: the body's z, then the four wheel speeds (State's first nine)
WHEELS_STATE = State.omega_2l + 1


def wheel_stage_functions(
    car: CarModel, dt: float, substeps: int
) -> tuple[ca.Function, ca.Function]:
    """The optimal-control problem's building blocks on the body and its wheels, x = [u_f, v,
    r, phi, dphi, omega_1r, omega_1l, omega_2r, omega_2l] (the plant's eqs 5-8 and its body,
    without the path), torques u in kN m: ``step(x, u, delta, mu)`` -> x after ``dt``
    (``substeps`` steps of :func:`models.integration.semi_implicit_step`: the wheel speeds
    linearly implicit, the body explicit; inputs held) and ``point(x, u, delta, mu)`` -> (each
    wheel's slip margin kappa_i + kappa_peak(mu) [-], >= 0 on the stable side of the pure-slip
    peak, du_f/dt, electrical power of the motor [W], > 0 into the battery while braking).
    The slips are the states' (:meth:`models.vehicle.VehicleModel.slips_from_wheel_speeds`):
    no equation to solve, so the step is defined at and beyond the peak, where a wheel locks
    as the plant's does."""
    model = car.vehicle
    x, u = ca.SX.sym("x", WHEELS_STATE), ca.SX.sym("u", Input.size())
    delta, mu = ca.SX.sym("delta"), ca.SX.sym("mu")
    # the plant's derivative; its path entries (heading 0) are not part of the state
    full = ca.vertcat(x, ca.SX.zeros(State.size() - WHEELS_STATE))
    dx, forces = model.plant(full, u * KN, delta, mu)
    names = ["x", "u", "delta", "mu"]
    dynamics = ca.Function("wheel_dynamics", [x, u, delta, mu], [dx[:WHEELS_STATE]], names, ["dx"])
    step = semi_implicit_step(dynamics, WHEEL_SPEEDS, dt / substeps, substeps)
    omega = x[WHEEL_SPEEDS]
    margin = forces.kappa + model.tyre.peak_slips(mu)[0]
    du = dx[BODY][Reduced.u_f]
    omega_motor = (omega[0] + omega[1]) / 2  # the front wheels' mean, the motor's through its gear
    power = car.powertrain.motor_power(u[Input.M_rb] * KN, omega_motor)
    point = ca.Function("nmpc_wheel_point", [x, u, delta, mu], [margin, du, power])
    return step, point
