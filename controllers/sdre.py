"""SDRE braking controller (paper section 3): one step decides the yaw moment and the split.

At every sample: the SDC matrices A(z), B(z) of the reduced model at the current state and the
previous command (:mod:`models.sdc`); the augmented weights Q + W_z(z), R + W_u(u) (eqs 35-37);
the ARE (34) by Newton-Kleinman warm-started from the previous P (:mod:`controllers.riccati`);
the gain K = R^-1 B^T P (33) and the law u = -K (z - z_des) (31).

Units. The paper gives its weights without units. Here Q acts on z in [m/s, m/s, deg/s, deg,
deg/s] (``angle_unit: deg``, the units vehicle-dynamics engineers state yaw rate and roll in;
``rad`` gives SI) and R on torques in ``torque_unit`` (default kN m). In SI the paper's Q2
weights on r and phi are 3283x smaller and change nothing (the paper study shows both).

Reference z_des = [u_des, v_des, r_des, phi_des, 0]: r_des from the reference model; v_des =
u_f tan(beta_des), beta_des the reference model's steady side slip (the linear bicycle's at
r_des), or 0 as NOTES.md suggests (tuning ``sideslip_reference``) — in a steady turn the car's
side slip is not 0 (-0.7 deg in the paper's turn), and a v_des = 0 makes even Q1 fight it
through the cross terms of P; phi_des the steady roll angle of r_des (eq 4 at rest:
phi = -m h' u r / (c_phi1 + c_phi2 - m g h' - (m h'^2 + I_y - I_z) r^2)) or 0 (tuning).

Feed-forward: the steady target. A proportional law holds a deceleration only with a standing
error, and which actuators carry the demand is the crux of the paper. So the law regulates
around a steady target (z_s, u_s) computed at every sample from the same SDC model and the same
weights: min (z_s - z_des)' Q (z_s - z_des) + u_s' R u_s subject to A z_s + B u_s + w =
[-decel_cmd, 0, 0, 0, 0] at the current speed (an equality-constrained least-squares problem,
solved by its KKT system), then u = u_s - K (z - z_s). With no weight on the lateral states
(Q1) the target splits the demand in proportion to 1/R: about 83 % motor (NOTES.md); with
weight on them (Q2) it pays, through B's lateral rows, for the cornering force that front
braking takes away, which grows as the front tyres near saturation.

Penalties (eqs 36-37), each w = rho / (h^2 + sigma^2) with h the distance to the boundary:
motor torque limit (speed-dependent map and the battery's charge-power limit the reference
carries) on M_rb; each tyre's friction limit (the torque the friction ellipse leaves beside the
current lateral force) on the torques of that wheel; yaw-rate error and side-slip bounds on the
r and v weights. The lower bound u >= 0 is not a penalty: a larger weight only shrinks an input
towards zero and cannot stop it changing sign, so it is enforced by the final clipping to the
hard bounds (0 <= u, M_rb <= motor limit, friction torques <= ``max_friction_torque``), which
the statistics count.

The defaults rho = 1e-5, sigma = 0.01 kN m for the torque penalties make them negligible away
from a bound (2 % of R_motor 0.1 kN m from it) and about 2 R_motor at it, the barrier the
paper describes; without the tyre penalty the Q2 target's yaw moment overloads the inner front
wheel, which then locks (the plant has no ABS) and stays locked.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np
from pydantic import Field

from controllers.base import Command, ControlContext, Reference, Tuning, motor_torque_limit
from controllers.riccati import RiccatiSolution, solve_are
from models.build import CarModel
from models.compiled import compiled
from models.layout import WHEEL_TORQUES, Input, Reduced
from models.sdc import sdc_function


class Penalty(Tuning):
    """w = rho / (h^2 + sigma^2); rho = 0 switches the penalty off."""

    rho: float = Field(ge=0.0)
    sigma: float = Field(gt=0.0)


class SDRETuning(Tuning):
    """Weights, scaling, iteration limit and the constraint penalties of the SDRE controller."""

    Q: tuple[float, float, float, float, float] = (1.0, 0.01, 0.01, 0.001, 0.0)
    R: tuple[float, float, float, float, float] = (1.0, 1.0, 1.0, 1.0, 0.05)
    torque_unit: float = Field(default=1000.0, gt=0.0)  # N m per input unit of R
    kleinman_max_iter: int = Field(default=4, ge=1, le=50)
    kleinman_tol: float = Field(default=1e-10, gt=0.0)
    # the ARE solver: the paper's Newton-Kleinman, or a reference (SciPy, python-control/SLICOT)
    riccati_solver: str = Field(default="kleinman", pattern="^(kleinman|scipy|care)$")
    angle_unit: str = Field(default="deg", pattern="^(deg|rad)$")  # units Q's r, phi, dphi act in
    roll_reference: str = Field(default="steady", pattern="^(steady|zero)$")
    sideslip_reference: str = Field(default="steady", pattern="^(steady|zero)$")
    motor_penalty: Penalty = Penalty(rho=1e-5, sigma=0.01)  # h in torque units
    tyre_penalty: Penalty = Penalty(rho=1e-5, sigma=0.01)  # h in torque units
    yaw_error_bound: float = Field(default=0.1, gt=0.0)  # rad/s
    yaw_penalty: Penalty = Penalty(rho=1e-6, sigma=0.02)  # h in rad/s
    sideslip_bound_deg: float = Field(default=3.0, gt=0.0)
    sideslip_penalty: Penalty = Penalty(rho=1e-6, sigma=0.1)  # h in m/s of v
    max_friction_torque: float = Field(default=3000.0, gt=0.0)  # N m per wheel


def _penalty(p: Penalty, h: float) -> float:
    return p.rho / (max(h, 0.0) ** 2 + p.sigma**2) if p.rho > 0 else 0.0


class SDRE:
    """The paper's controller; see the module docstring for the law and its parts."""

    def __init__(self, car: CarModel, tuning: SDRETuning) -> None:
        self.car = car
        self.tuning = tuning
        sdc = sdc_function(car.vehicle)
        z, u = ca.SX.sym("z", Reduced.size()), ca.SX.sym("u", Input.size())
        delta, mu = ca.SX.sym("delta"), ca.SX.sym("mu")
        A, B, w, Fz, Fy = sdc(z, u, delta, mu)
        limit = car.powertrain.regen_limit(z[Reduced.u_f] / car.params.vehicle.R)
        # one flat output: a single conversion to numpy per step
        flat = ca.vertcat(ca.vec(A), ca.vec(B), w, Fz, Fy, limit)
        self._point = compiled(ca.Function("sdre_point", [z, u, delta, mu], [flat]))
        angle = math.pi / 180.0 if tuning.angle_unit == "deg" else 1.0
        scale = np.array([1.0, 1.0, angle, angle, angle])  # z_SI = scale * z_tuning
        self.Q = np.diag(np.asarray(tuning.Q) / scale**2)
        self.R = np.diag(tuning.R)
        v = car.params.vehicle
        self._roll_gain = v.m * v.h_roll
        self._roll_stiffness = v.c_phi1 + v.c_phi2 - v.m * v.g * v.h_roll
        self._roll_centrifugal = v.m * v.h_roll**2 + v.I_y - v.I_z

    def reset(self, context: ControlContext) -> None:
        self.mu = context.mu
        self.P: np.ndarray | None = None
        self.u_prev = np.zeros(Input.size())

    def _weights(self, z, reference, u_prev, limit, Fz, Fy) -> tuple[np.ndarray, np.ndarray]:
        tu, unit = self.tuning, self.tuning.torque_unit
        R_eff = self.R.copy()
        R_eff[4, 4] += _penalty(tu.motor_penalty, (limit - u_prev[Input.M_rb]) / unit)
        if tu.tyre_penalty.rho > 0:
            radius = self.car.params.vehicle.R
            capacity = radius * np.sqrt(np.maximum((self.mu * Fz) ** 2 - Fy**2, 0.0))
            margin = (capacity - WHEEL_TORQUES @ u_prev) / unit
            for i in range(4):
                R_eff[i, i] += _penalty(tu.tyre_penalty, margin[i])
            R_eff[4, 4] += _penalty(tu.tyre_penalty, min(margin[0], margin[1]))
        Q_eff = self.Q.copy()
        yaw_margin = tu.yaw_error_bound - abs(z[Reduced.r] - reference.r_des)
        Q_eff[Reduced.r, Reduced.r] += _penalty(tu.yaw_penalty, yaw_margin)
        v_bound = math.tan(math.radians(tu.sideslip_bound_deg)) * z[Reduced.u_f]
        Q_eff[Reduced.v, Reduced.v] += _penalty(tu.sideslip_penalty, v_bound - abs(z[Reduced.v]))
        return Q_eff, R_eff

    def _roll_reference(self, u_f: float, r_des: float) -> float:
        if self.tuning.roll_reference == "zero":
            return 0.0
        stiffness = self._roll_stiffness - self._roll_centrifugal * r_des**2
        return -self._roll_gain * u_f * r_des / stiffness

    @staticmethod
    def _target(
        A: np.ndarray,
        B: np.ndarray,
        w: np.ndarray,
        Q: np.ndarray,
        R: np.ndarray,
        z: np.ndarray,
        z_des: np.ndarray,
        decel: float,
        upper: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Steady target (z_s, u_s): min (z_s - z_des)' Q (z_s - z_des) + u_s' R u_s subject to
        A z_s + B u_s + w = [-decel, 0, 0, 0, 0] at the current speed and 0 <= u_s <= upper.

        The equality-constrained problem is one KKT solve; the bounds are met by an active set:
        inputs beyond a bound are fixed at it and the KKT system solved again (at most once per
        input), so a target never asks for what the clipping would take away.
        """
        lat = slice(1, Reduced.size())
        n_x, n_u = Reduced.size() - 1, Input.size()
        n = n_x + n_u
        G = np.hstack([A[:, lat], B])
        c = -w - A[:, Reduced.u_f] * z[Reduced.u_f]
        c[Reduced.u_f] -= decel
        # a tiny weight on the lateral states keeps the system regular where Q has zeros
        H = np.zeros((n, n))
        H[:n_x, :n_x] = Q[lat, lat] + 1e-9 * np.eye(n_x)
        H[n_x:, n_x:] = R
        y_des = np.concatenate([z_des[lat], np.zeros(n_u)])
        fixed: dict[int, float] = {}
        for _ in range(n_u + 1):
            rows = [G] + [np.eye(n)[[n_x + i]] for i in fixed]
            E = np.vstack(rows)
            rhs_eq = np.concatenate([c, list(fixed.values())])
            kkt = np.block([[H, E.T], [E, np.zeros((E.shape[0], E.shape[0]))]])
            y = np.linalg.lstsq(kkt, np.concatenate([H @ y_des, rhs_eq]), rcond=None)[0]
            u_s = y[n_x:n]
            low = [i for i in range(n_u) if i not in fixed and u_s[i] < 0.0]
            high = [i for i in range(n_u) if i not in fixed and u_s[i] > upper[i]]
            if not low and not high:
                break
            fixed.update({i: 0.0 for i in low} | {i: float(upper[i]) for i in high})
        z_s = np.concatenate([[z[Reduced.u_f]], y[:n_x]])
        return z_s, u_s

    def operating_point(self, z: np.ndarray, delta: float) -> tuple:
        """A, B [SI], w, Fz, Fy per wheel and the motor limit at z and the previous command."""
        flat = self._point(z, self.u_prev, delta, self.mu).full().ravel()
        n, m = Reduced.size(), Input.size()
        A = flat[: n * n].reshape(n, n, order="F")
        B = flat[n * n : n * n + n * m].reshape(n, m, order="F")
        rest = flat[n * n + n * m :]
        return A, B, rest[:n], rest[n : n + 4], rest[n + 4 : n + 8], float(rest[-1])

    def gain(
        self, z: np.ndarray, reference: Reference
    ) -> tuple[np.ndarray, RiccatiSolution, dict[str, np.ndarray | float]]:
        """K (in torque units per SI state), the ARE solution, and the SDC data at this sample."""
        tu = self.tuning
        A, B, w, Fz, Fy, map_limit = self.operating_point(z, reference.delta)
        limit = motor_torque_limit(self.car, z[Reduced.u_f], map_limit, reference)
        point = {"A": A, "B": B * tu.torque_unit, "w": w, "limit": limit}
        Q_eff, R_eff = self._weights(z, reference, self.u_prev, limit, Fz, Fy)
        point |= {"Q": Q_eff, "R": R_eff}
        sol = solve_are(
            tu.riccati_solver,
            A,
            point["B"],
            Q_eff,
            R_eff,
            self.P,
            tu.kleinman_max_iter,
            tu.kleinman_tol,
        )
        return np.linalg.solve(R_eff, point["B"].T @ sol.P), sol, point

    def step(self, t: float, z: np.ndarray, reference: Reference) -> Command:
        start = time.perf_counter_ns()
        tu, unit = self.tuning, self.tuning.torque_unit
        K, sol, pt = self.gain(z, reference)
        self.P = sol.P
        beta_des = reference.beta_des if tu.sideslip_reference == "steady" else 0.0
        z_des = np.array(
            [
                z[Reduced.u_f],
                z[Reduced.u_f] * math.tan(beta_des),
                reference.r_des,
                self._roll_reference(z[Reduced.u_f], reference.r_des),
                0.0,
            ]
        )
        upper = np.array([tu.max_friction_torque] * 4 + [pt["limit"]])
        z_target, u_target = self._target(
            pt["A"], pt["B"], pt["w"], pt["Q"], pt["R"], z, z_des, reference.decel_cmd, upper / unit
        )
        raw = (u_target - K @ (z - z_target)) * unit
        torques = np.clip(raw, 0.0, upper)
        clipped = int(np.count_nonzero(np.abs(torques - raw) > 1e-9 * unit))
        self.u_prev = torques
        stats = {
            "riccati_residual": sol.residual,
            "clipped": float(clipped),
            "riccati_restart": float(sol.restarted),
            "target_v": float(z_target[Reduced.v]),
            "target_r": float(z_target[Reduced.r]),
        }
        status = "restart" if sol.restarted else ("clipped" if clipped else "ok")
        return Command(torques, time.perf_counter_ns() - start, sol.iterations, status, stats)
