"""Steady-state cornering of the full 8-DOF plant, and the linear bicycle model it reduces to.

Steady cornering at constant speed needs a small drive torque (the front tyres' lateral force
has a rearward component through the steer angle); it is applied by the front motor as a
negative ``M_rb``. Units SI; signs as :mod:`models.layout`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np
from scipy.optimize import brentq, root

from models.layout import WHEEL_SPEEDS, State
from models.smooth import Expr, smooth_abs
from models.vehicle import PlantFunctions, VehicleModel

R_DES_FRICTION_FRACTION = 0.85  # |r_des| <= 0.85 mu g / u_f (usual for yaw control, Rajamani)


class SteadyStateError(RuntimeError):
    """No steady cornering state exists (or was found) for the requested conditions."""


@dataclass(frozen=True)
class LinearBicycle:
    """Single-track model from the tyre's cornering stiffness at the static loads."""

    L: float  # wheelbase [m]
    C_front: float  # front axle cornering stiffness [N/rad]
    C_rear: float  # rear axle cornering stiffness [N/rad]
    K_us: float  # understeer gradient [rad s^2/m]; > 0 understeer, < 0 oversteer

    def yaw_rate_gain(self, speed: float) -> float:
        """Steady r / delta [1/s] at ``speed`` [m/s]."""
        return speed / (self.L + self.K_us * speed**2)

    def steady_sideslip(self, speed, r, a: float, b: float, m: float):
        """Steady side slip at the CG [rad] when turning at yaw rate r [rad/s]: the rear axle
        carries m a_y a / L, so beta = b r / u - m a u r / (L C_rear). Works on CasADi too."""
        return b * r / speed - m * a * speed * r / (self.L * self.C_rear)


def linear_bicycle(model: VehicleModel, mu: float) -> LinearBicycle:
    """Axle cornering stiffnesses from the tyre's slope at zero slip (CasADi derivative)."""
    p = model.p
    k, a = ca.SX.sym("kappa"), ca.SX.sym("alpha")
    Fy = model.tyre.forces(k, a, 1.0, mu)[1]
    K_per_Fz = float(ca.Function("K", [k, a], [ca.jacobian(Fy, a)])(0.0, 0.0))
    C_f = 2.0 * K_per_Fz * float(model.Fz_static[0])
    C_r = 2.0 * K_per_Fz * float(model.Fz_static[2])
    return LinearBicycle(p.L, C_f, C_r, p.m / p.L * (p.b / C_f - p.a / C_r))


def reference_model(model: VehicleModel, u_f: Expr, delta: Expr, mu: Expr) -> tuple[Expr, Expr]:
    """The yaw-control reference (r_des [rad/s], beta_ref [rad]) at speed ``u_f`` [m/s], steer
    ``delta`` [rad] and friction ``mu``: the steady linear bicycle's yaw rate
    u_f delta / (L + K_us u_f^2), bounded by 0.85 mu g / u_f, and its steady side slip at r_des
    (rear axle force m a_y a / L). CasADi expressions or floats."""
    p = model.p
    bicycle = linear_bicycle(model, 0.5)  # independent of mu (stiffness per load)
    u_d = smooth_abs(u_f, p.v_eps)
    r_bound = R_DES_FRICTION_FRACTION * mu * p.g / u_d
    r_des = ca.fmin(ca.fmax(u_f * delta / (p.L + bicycle.K_us * u_f**2), -r_bound), r_bound)
    return r_des, bicycle.steady_sideslip(u_d, r_des, p.a, p.b, p.m)


@dataclass(frozen=True)
class SteadyCornering:
    """A steady cornering state of the plant."""

    x: np.ndarray  # full state [State]
    drive_torque: float  # front drive torque holding the speed [N m]
    delta: float  # steer angle [rad]
    a_y: float  # lateral acceleration r u_f [m/s^2]


class SteadyStateSolver:
    """Newton solves of the plant's steady cornering equations, built once per model."""

    def __init__(self, model: VehicleModel, plant: PlantFunctions) -> None:
        self.model = model
        self.plant = plant

    @cached_property
    def _residual(self) -> ca.Function:
        w = ca.SX.sym("w", 8)  # v, r, phi, omega x4, drive torque
        speed, delta, mu = ca.SX.sym("speed"), ca.SX.sym("delta"), ca.SX.sym("mu")
        x = ca.vertcat(speed, w[0], w[1], w[2], 0.0, w[3:7], 0.0, 0.0, 0.0)
        u = ca.vertcat(0.0, 0.0, 0.0, 0.0, -w[7])
        dx = self.plant.dynamics(x, u, delta, mu)
        res = ca.vertcat(dx[State.u_f], dx[State.v], dx[State.r], dx[State.dphi], dx[WHEEL_SPEEDS])
        return ca.Function("steady", [w, speed, delta, mu], [res, ca.jacobian(res, w)])

    def at_steer(self, speed: float, delta: float, mu: float) -> SteadyCornering:
        """Steady state at ``speed`` [m/s] and front steer ``delta`` [rad] on friction ``mu``."""
        p = self.model.p
        w0 = np.r_[0.0, speed * delta / p.L, 0.0, np.full(4, speed / p.R), 0.0]
        f = self._residual

        def residual_of(w: np.ndarray) -> np.ndarray:
            return np.asarray(f(w, speed, delta, mu)[0]).ravel()

        def jacobian_of(w: np.ndarray) -> np.ndarray:
            return np.asarray(f(w, speed, delta, mu)[1])

        sol = root(residual_of, w0, jac=jacobian_of, tol=1e-12)
        residual = np.abs(np.asarray(f(sol.x, speed, delta, mu)[0])).max()
        if not sol.success or residual > 1e-6:
            raise SteadyStateError(
                f"no steady cornering found at {speed:.2f} m/s, delta = {delta:.5f} rad, "
                f"mu = {mu}: {sol.message} (residual {residual:.2e})"
            )
        w = sol.x
        x = State.vector(u_f=speed, v=w[0], r=w[1], phi=w[2])
        x[WHEEL_SPEEDS] = w[3:7]
        return SteadyCornering(x=x, drive_torque=float(w[7]), delta=delta, a_y=w[1] * speed)

    def at_lateral_acceleration(self, speed: float, a_y: float, mu: float) -> SteadyCornering:
        """Steady state whose lateral acceleration is ``a_y`` [m/s^2] (> 0: left turn)."""
        bicycle_delta = a_y * self.model.p.L / speed**2

        def gap(delta: float) -> float:
            return self.at_steer(speed, delta, mu).a_y - a_y

        hi = 1.2 * bicycle_delta
        while gap(hi) * np.sign(a_y) < 0:
            hi *= 1.5
            if abs(hi) > 0.2:
                raise SteadyStateError(
                    f"a_y = {a_y} m/s^2 at {speed} m/s is beyond what the tyres hold on mu = {mu}"
                )
        delta = brentq(gap, 0.0, hi, xtol=1e-12)
        return self.at_steer(speed, delta, mu)
