"""The paper's 8-DOF vehicle (eqs 1-17, read as docs/modelling.md corrects them), CasADi SX.

States and inputs follow :mod:`models.layout` (named, with its sign conventions); units SI.
The chassis equations (1)-(4) couple the accelerations through a state-dependent mass matrix,
solved symbolically. Wheel loads follow eqs (13)-(17); because the tyre force is linear in the
load at fixed slips (slip stiffness proportional to Fz, D = mu Fz), the load transfer, which
depends on the axle side forces, which depend on the loads, is solved in closed form (a 3x3
linear system with the optional quasi-static longitudinal transfer), not iterated.

:class:`VehicleModel` holds the expression builders that the full plant and the controllers'
reduced model (:mod:`models.reduced`) share, so the equations exist once.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from models.layout import (
    BODY,
    IS_FRONT,
    SIDE,
    WHEEL_SPEEDS,
    WHEEL_TORQUES,
    Input,
    Reduced,
    State,
    Wheel,
)
from models.parameters import ModelParams, VehicleParams
from models.smooth import Expr, smooth_abs, smooth_positive
from models.tyre import MagicFormulaTyre


@dataclass(frozen=True)
class TyreForces:
    """Per-wheel tyre quantities (4-vectors in :class:`Wheel` order)."""

    Fx: ca.SX  # longitudinal force, wheel axes [N]
    Fy: ca.SX  # lateral force, wheel axes [N]
    Fz: ca.SX  # vertical load [N]
    F_X: ca.SX  # force along the vehicle x axis [N]
    F_Y: ca.SX  # force along the vehicle y axis [N]
    kappa: ca.SX  # longitudinal slip [-]
    alpha: ca.SX  # slip angle [rad]
    dFx_dkappa: ca.SX  # slope of Fx in kappa at fixed load and slip angle [N]


class VehicleModel:
    """Expression builders of the 8-DOF model for one parameter set; mu is a symbolic input."""

    def __init__(self, params: ModelParams) -> None:
        self.p: VehicleParams = params.vehicle
        self.tyre = MagicFormulaTyre(params.tyre)
        p = self.p
        self.x_pos = np.where(IS_FRONT > 0, p.a, -p.b)  # wheel x positions [m]
        self.y_pos = SIDE * p.l  # wheel y positions [m]
        self.Fz_static = 0.5 * p.m * p.g * np.where(IS_FRONT > 0, p.b, p.a) / p.L
        kappa, alpha = ca.SX.sym("kappa", 4), ca.SX.sym("alpha", 4)
        # one friction for the four wheels (the controllers' models), or one per wheel (the
        # plant on a road of patches)
        self._unit_forces, self._unit_forces_per_wheel = (
            self._unit_forces_function(kappa, alpha, ca.SX.sym("mu", n)) for n in (1, 4)
        )

    def _unit_forces_function(self, kappa: ca.SX, alpha: ca.SX, mu: ca.SX) -> ca.Function:
        fx, fy = self.tyre.forces(kappa, alpha, 1.0, mu)
        return ca.Function(
            f"unit_tyre_forces_{mu.numel()}",
            [kappa, alpha, mu],
            [fx, fy, ca.diag(ca.jacobian(fx, kappa))],
            ["kappa", "alpha", "mu"],
            ["fx", "fy", "dfx_dkappa"],
        )

    # -- kinematics ----------------------------------------------------------------------
    def slip_angles(self, z: ca.SX, delta: Expr) -> ca.SX:
        """Per-wheel slip angles, eqs (19)-(20), equal left and right [rad]."""
        p = self.p
        u_d = smooth_abs(z[Reduced.u_f], p.v_eps)
        alpha_1 = delta - (z[Reduced.v] + p.a * z[Reduced.r]) / u_d
        alpha_2 = -(z[Reduced.v] - p.b * z[Reduced.r]) / u_d
        return ca.vertcat(alpha_1, alpha_1, alpha_2, alpha_2)

    def wheel_centre_speeds(self, z: ca.SX, delta: Expr) -> ca.SX:
        """Speed of each wheel centre along its heading [m/s] (front ones through delta)."""
        vx = z[Reduced.u_f] - self.y_pos * z[Reduced.r]
        vy = z[Reduced.v] + self.x_pos * z[Reduced.r]
        return vx * (IS_FRONT * ca.cos(delta) + (1 - IS_FRONT)) + vy * IS_FRONT * ca.sin(delta)

    def slips_from_wheel_speeds(self, z: ca.SX, omega: ca.SX, delta: Expr) -> ca.SX:
        """kappa_i = (R omega_i - u_wi) / u_wi, the denominator bounded smoothly by v_eps."""
        u_w = self.wheel_centre_speeds(z, delta)
        return (self.p.R * omega - u_w) / smooth_abs(u_w, self.p.v_eps)

    # -- forces --------------------------------------------------------------------------
    def _to_vehicle_axes(self, fx: ca.SX, fy: ca.SX, delta: Expr) -> tuple[ca.SX, ca.SX]:
        c = IS_FRONT * ca.cos(delta) + (1 - IS_FRONT)
        s = IS_FRONT * ca.sin(delta)
        return fx * c - fy * s, fx * s + fy * c

    def wheel_loads(self, z: ca.SX, e: ca.SX, g: ca.SX) -> ca.SX:
        """Vertical loads from eqs (13)-(17) [N], given the vehicle-axes forces per unit load.

        Unknowns w = [dFz_1, dFz_2, dFz_x]: lateral transfer per axle (right wheels gain) and,
        if enabled, longitudinal transfer per front wheel, -m h_cg a_x / (2 L), a_x = sum F_X / m.
        """
        p = self.p
        T = np.array([[1.0, 0, 1], [-1, 0, 1], [0, 1, -1], [0, -1, -1]])
        axle = np.array([[1.0, 1, 0, 0], [0, 0, 1, 1]])
        long_gain = p.h_cg / (2.0 * p.L) if p.longitudinal_load_transfer else 0.0
        phi, dphi = z[Reduced.phi], z[Reduced.dphi]
        roll_moment = ca.vertcat(
            -p.c_phi1 * phi - p.k_phi1 * dphi, -p.c_phi2 * phi - p.k_phi2 * dphi
        )
        A = ca.SX(np.diag([2 * p.l, 2 * p.l, 1.0]))
        b = ca.SX.zeros(3)
        for i in range(2):
            gi = g * axle[i]
            A[i, :] -= p.h_rc * (gi.T @ T)
            b[i] = roll_moment[i] + p.h_rc * ca.dot(gi, self.Fz_static)
        A[2, :] += long_gain * (e.T @ T)
        b[2] = -long_gain * ca.dot(e, self.Fz_static)
        return self.Fz_static + T @ ca.solve(A, b)

    def tyre_forces(self, z: ca.SX, kappa: ca.SX, delta: Expr, mu: Expr) -> TyreForces:
        """Tyre forces at given slips, with the loads they imply; ``mu`` one friction for the
        four wheels or a 4-vector in :class:`Wheel` order."""
        alpha = self.slip_angles(z, delta)
        per_wheel = isinstance(mu, ca.SX | ca.MX | ca.DM) and mu.numel() == 4
        unit = self._unit_forces_per_wheel if per_wheel else self._unit_forces
        fx, fy, dfx = unit(kappa, alpha, mu)
        e, g = self._to_vehicle_axes(fx, fy, delta)
        Fz = smooth_positive(self.wheel_loads(z, e, g), self.p.Fz_eps)
        return TyreForces(fx * Fz, fy * Fz, Fz, e * Fz, g * Fz, kappa, alpha, dfx * Fz)

    # -- chassis ---------------------------------------------------------------------------
    def mass_matrix(self, phi: Expr) -> ca.SX:
        """Mass matrix of eqs (1)-(4) acting on [du_f, dv, dr, d2phi]."""
        p = self.p
        J = p.I_z * p.theta_r - p.I_xz
        mh = p.m * p.h_roll
        M = ca.SX.zeros(4, 4)
        M[0, 0], M[0, 2] = p.m, -mh * phi
        M[1, 1], M[1, 3] = p.m, mh
        M[2, 0], M[2, 2], M[2, 3] = -mh * phi, p.I_z, J
        M[3, 1], M[3, 2], M[3, 3] = mh, J, p.I_x + mh * p.h_roll
        return M

    def chassis_rhs(self, z: ca.SX, forces: TyreForces, frozen: ca.SX | None = None) -> ca.SX:
        """Right-hand side of eqs (1)-(4): tyre forces and the velocity-product terms.

        Each product of two states is written coefficient x state, the coefficient taken from
        ``frozen`` (default ``z``): with ``frozen = z`` this is the model itself; with ``frozen``
        a fixed operating point it is linear in ``z``: the SDC factorisation (r v -> (r) v,
        2 h' r dphi -> (2 h' dphi) r, r^2 phi -> (r^2) phi, r v phi -> (r v) phi, and u_f r ->
        (u_f) r in eqs (2) and (4)). Appendix 1 writes eq (2)'s centripetal term as (-r) u_f;
        (-u_f) r is used instead because it makes A(z) the Jacobian at straight running, so the
        SDRE reduces to the LQR of the linearised model there (tests/test_sdre.py).
        """
        p = self.p
        v, r, phi, dphi = z[Reduced.v], z[Reduced.r], z[Reduced.phi], z[Reduced.dphi]
        zf = z if frozen is None else frozen
        uc, vc, rc, dphic = zf[Reduced.u_f], zf[Reduced.v], zf[Reduced.r], zf[Reduced.dphi]
        F_X = ca.sum1(forces.F_X)
        F_Y = ca.sum1(forces.F_Y)
        M_Z = ca.dot(self.x_pos, forces.F_Y) - ca.dot(self.y_pos, forces.F_X)
        mh = p.m * p.h_roll
        return ca.vertcat(
            F_X + p.m * rc * v + 2 * mh * dphic * r,
            F_Y - p.m * uc * r + mh * rc * rc * phi,
            M_Z - mh * rc * vc * phi,
            -mh * uc * r
            + (mh * p.h_roll + p.I_y - p.I_z) * rc * rc * phi
            - (p.k_phi1 + p.k_phi2) * dphi
            - (p.c_phi1 + p.c_phi2 - p.m * p.g * p.h_roll) * phi,
        )

    def chassis_accelerations(self, z: ca.SX, forces: TyreForces) -> ca.SX:
        """[du_f, dv, dr, d2phi] from eqs (1)-(4), solving the mass matrix symbolically."""
        return ca.solve(self.mass_matrix(z[Reduced.phi]), self.chassis_rhs(z, forces))

    def body_derivative(self, z: ca.SX, forces: TyreForces) -> ca.SX:
        """dz/dt of z = [u_f, v, r, phi, dphi]."""
        acc = self.chassis_accelerations(z, forces)
        return ca.vertcat(acc[0], acc[1], acc[2], z[Reduced.dphi], acc[3])

    def imu_specific_force(self, z: ca.SX, forces: TyreForces) -> tuple[ca.SX, ca.SX]:
        """What an accelerometer at the CG on the rolling body measures [m/s^2]: the specific
        force of the car (tyre-force sums over the mass, vehicle axes) and, in y, the gravity
        component of the body's roll: f_y = (sum F_Y / m) cos(phi) - g sin(phi) (phi > 0 leans
        left, so the outward roll of a left turn adds to the reading). No pitch (the model has
        none), so f_x = sum F_X / m."""
        p = self.p
        phi = z[Reduced.phi]
        f_x = ca.sum1(forces.F_X) / p.m
        f_y = ca.sum1(forces.F_Y) / p.m * ca.cos(phi) - p.g * ca.sin(phi)
        return f_x, f_y

    @staticmethod
    def wheel_torques(u: ca.SX) -> ca.SX:
        """Total braking torque per wheel, eqs (9)-(12): motor split equally to the front wheels."""
        return ca.mtimes(ca.DM(WHEEL_TORQUES), u)

    # -- the full plant ----------------------------------------------------------------------
    def plant(self, x: ca.SX, u: ca.SX, delta: Expr, mu: Expr) -> tuple[ca.SX, TyreForces]:
        """dx/dt of the full state and the tyre forces behind it."""
        p = self.p
        z = x[BODY]
        omega = x[WHEEL_SPEEDS]
        kappa = self.slips_from_wheel_speeds(z, omega, delta)
        forces = self.tyre_forces(z, kappa, delta, mu)
        # brake torque opposes rotation; tanh makes the sign smooth through standstill
        M_br = self.wheel_torques(u) * ca.tanh(omega / p.omega_eps)
        domega = (-M_br - p.R * forces.Fx) / p.I_w
        psi = x[State.psi]
        u_f, v = x[State.u_f], x[State.v]
        path = ca.vertcat(
            u_f * ca.cos(psi) - v * ca.sin(psi), u_f * ca.sin(psi) + v * ca.cos(psi), x[State.r]
        )
        return ca.vertcat(self.body_derivative(z, forces), domega, path), forces


@dataclass(frozen=True)
class PlantFunctions:
    """CasADi Functions of the full plant, all (x[12], u[5], delta, mu) -> ..."""

    dynamics: ca.Function  # -> dx [12]
    signals: ca.Function  # -> Fx, Fy, Fz, kappa, alpha [4 each], a_x, a_y, utilisation [4]


def plant_functions(model: VehicleModel) -> PlantFunctions:
    """Build the plant's Functions (SX) once per parameter set."""
    x = ca.SX.sym("x", State.size())
    u = ca.SX.sym("u", Input.size())
    delta, mu = ca.SX.sym("delta"), ca.SX.sym("mu")
    dx, f = model.plant(x, u, delta, mu)
    args, names = [x, u, delta, mu], ["x", "u", "delta", "mu"]
    a_x = dx[State.u_f] - x[State.r] * x[State.v]
    a_y = dx[State.v] + x[State.r] * x[State.u_f]
    utilisation = ca.sqrt(f.Fx**2 + f.Fy**2) / (mu * f.Fz)
    return PlantFunctions(
        dynamics=ca.Function("vehicle_dynamics", args, [dx], names, ["dx"]),
        signals=ca.Function(
            "vehicle_signals",
            args,
            [f.Fx, f.Fy, f.Fz, f.kappa, f.alpha, a_x, a_y, utilisation],
            names,
            ["Fx", "Fy", "Fz", "kappa", "alpha", "a_x", "a_y", "utilisation"],
        ),
    )


def free_rolling_state(model: VehicleModel, speed: float) -> np.ndarray:
    """Straight running at ``speed`` [m/s] with all wheels free rolling (kappa = 0)."""
    values = {"u_f": speed} | {f"omega_{w.name[1:]}": speed / model.p.R for w in Wheel}
    return State.vector(**values)
