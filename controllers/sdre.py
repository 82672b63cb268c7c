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
r_des), or 0 (a common simplification) (tuning ``sideslip_reference``) — in a steady turn the car's
side slip is not 0 (-0.7 deg in the paper's turn), and a v_des = 0 makes even Q1 fight it
through the cross terms of P; phi_des the steady roll angle of r_des (eq 4 at rest:
phi = -m h' u r / (c_phi1 + c_phi2 - m g h' - (m h'^2 + I_y - I_z) r^2)) or 0 (tuning).

Feed-forward: the steady target. A proportional law holds a deceleration only with a standing
error, and which actuators carry the demand is the crux of the paper. So the law regulates
around a steady target (z_s, u_s) computed at every sample from the same SDC model and the same
weights: min (z_s - z_des)' Q (z_s - z_des) + u_s' R u_s subject to A z_s + B u_s + w =
[-decel_cmd, 0, 0, 0, 0] at the current speed (an equality-constrained least-squares problem,
solved by its KKT system), then u = u_s - K (z - z_s). With no weight on the lateral states
(Q1) the target splits the demand in proportion to 1/R: about 83 % motor (docs/modelling.md); with
weight on them (Q2) it pays, through B's lateral rows, for the cornering force that front
braking takes away, which grows as the front tyres near saturation.

Penalties (eqs 36-37), each w = rho / (h^2 + sigma^2) with h the distance to the boundary:
motor torque limit (speed-dependent map and the battery's charge-power limit the reference
carries; with ``motor_boundary: front_friction`` also the front axle's friction) on M_rb;
each tyre's friction limit (the torque the friction ellipse leaves beside the current lateral
force) on the torques of that wheel; yaw-rate error and side-slip bounds on the r and v
weights. The lower bound u >= 0 is not a penalty: a larger weight only shrinks an input
towards zero and cannot stop it changing sign, so it is enforced by the final clipping to the
hard bounds (0 <= u, M_rb <= motor limit, friction torques <= the vehicle's
``max_friction_torque``), which the statistics count.

The defaults rho = 1e-5, sigma = 0.01 kN m for the torque penalties make them negligible away
from a bound (2 % of R_motor 0.1 kN m from it) and about 2 R_motor at it, the barrier the
paper describes (its own form, w = 1 / (h^2 + sigma^2), is rho = 1: a weight of 1e4 at the
bound and ~100 at 0.1 kN m from it); without the tyre penalty the Q2 target's yaw moment
overloads the inner front wheel, which then locks (the plant has no ABS) and stays locked.
"""

from __future__ import annotations

import time
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from controllers.base import Command, ControlContext, Reference, Tuning
from controllers.deployment import REFERENCE, Deployable, Deployment, Port, ports, torque_port
from controllers.riccati import RiccatiSolution, is_hurwitz, solve_are
from controllers.sdre_law import base_weights, sdre_law
from models.build import CarModel
from models.compiled import compiled
from models.layout import Input

# a warm-started step whose ARE residual is above this (or whose gain does not stabilise) is
# redone from a direct solve: measured residuals after 3 steps are < 1e-8 (issue 4's note)
RESTART_RESIDUAL = 1e-6


class Penalty(Tuning):
    """w = rho / (h^2 + sigma^2); rho = 0 switches the penalty off."""

    rho: float = Field(
        ge=0.0, description="scale, in the units of the weight times h^2; 0: off [weight h^2]"
    )
    sigma: float = Field(gt=0.0, description="width of the penalty, in the units of h [h]")


Weight = Annotated[float, Field(ge=0.0)]  # a state weight: 0 leaves the state free
Positive = Annotated[float, Field(gt=0.0)]  # an input weight: R must be positive definite


class SDRETuning(Tuning):
    """Weights, scaling, iteration limit and the constraint penalties of the SDRE controller."""

    Q: tuple[Weight, Weight, Weight, Weight, Weight] = Field(
        default=(1.0, 0.01, 0.01, 0.001, 0.0),
        description="state weights on the errors of u_f, v, r, phi, dphi (the paper's Q) "
        "[per squared SI unit of each state; r, phi, dphi in angle_unit]",
    )
    R: tuple[Positive, Positive, Positive, Positive, Positive] = Field(
        default=(1.0, 1.0, 1.0, 1.0, 0.05),
        description="input weights on M_fr1r, M_fr1l, M_fr2r, M_fr2l, M_rb (the paper's R) "
        "[1/torque_unit^2]",
    )
    torque_unit: float = Field(
        default=1000.0, gt=0.0, description="torque of one input unit in R [N m]"
    )
    kleinman_iterations: int = Field(
        default=3,
        ge=1,
        le=50,
        description="Newton-Kleinman steps per sample, a fixed count (what generated code "
        "runs) [-]",
    )
    # measured: 3 warm steps reproduce the paper study to 0.2 kJ; 10 cold ones cost 2.7x
    slip_newton_steps: int = Field(
        default=3,
        ge=1,
        le=20,
        description="Newton steps for the operating point's wheel slips, from the previous "
        "sample's slips [-]",
    )
    riccati_solver: Literal["kleinman", "scipy", "care"] = Field(
        default="kleinman",
        description="the ARE solver: the paper's Newton-Kleinman, or a reference (SciPy, "
        "python-control/SLICOT) [-]",
    )
    angle_unit: str = Field(
        default="deg",
        pattern="^(deg|rad)$",
        description="the unit Q's r, phi and dphi errors are weighted in (deg or rad) [-]",
    )
    roll_reference: str = Field(
        default="steady",
        pattern="^(steady|zero)$",
        description="roll angle target: the steady roll at r_des, or zero [-]",
    )
    sideslip_reference: str = Field(
        default="steady",
        pattern="^(steady|zero)$",
        description="side-slip target: the linear bicycle's steady side slip at r_des, or zero [-]",
    )
    motor_penalty: Penalty = Field(
        default=Penalty(rho=1e-5, sigma=0.01),
        description="adds rho / (h^2 + sigma^2) to R of M_rb, h the motor torque's margin to "
        "its limit; the paper's own form (eqs 36-37) has rho = 1 [h in torque_unit]",
    )
    motor_boundary: Literal["map", "front_friction"] | None = Field(
        default=None,
        description="the motor torque's limit (its penalty's boundary and its hard bound): the "
        "motor map within the battery's charge power (map, or left out), or (front_friction) "
        "also the front axle's friction: twice the smaller front wheel's friction-ellipse "
        "capacity, each carrying half the motor's torque (the paper: 'dependent on the "
        "available tire road friction coefficient at the front wheels') [-]",
    )
    tyre_penalty: Penalty = Field(
        default=Penalty(rho=1e-5, sigma=0.01),
        description="adds rho / (h^2 + sigma^2) to R of each wheel torque (and of M_rb, for the "
        "smaller front margin), h its margin to the wheel's friction capacity "
        "[h in torque_unit]",
    )
    yaw_error_bound: float = Field(
        default=0.1, gt=0.0, description="yaw-rate error the yaw penalty holds to [rad/s]"
    )
    yaw_penalty: Penalty = Field(
        default=Penalty(rho=1e-6, sigma=0.02),
        description="adds rho / (h^2 + sigma^2) to Q of r, h = yaw_error_bound - |r - r_des| "
        "[h in rad/s]",
    )
    sideslip_bound_deg: float = Field(
        default=3.0, gt=0.0, description="side slip the side-slip penalty holds to [deg]"
    )
    sideslip_penalty: Penalty = Field(
        default=Penalty(rho=1e-6, sigma=0.1),
        description="adds rho / (h^2 + sigma^2) to Q of v, h = tan(sideslip_bound_deg) u_f - "
        "|v| [h in m/s]",
    )


class SDRE(Deployable):
    """The paper's controller; see the module docstring for the law and its parts.

    The step is :func:`controllers.sdre_law.sdre_law`'s ``step`` (compiled), the same code
    ``workbench codegen sdre`` writes as C; the reference ARE solvers (``scipy``, ``care``) run
    its ``point`` and ``law`` around a Python solve instead.
    """

    def __init__(self, car: CarModel, tuning: SDRETuning) -> None:
        self.car = car
        self.tuning = tuning
        self.functions = sdre_law(car, tuning)
        self._point, self._law, self._step = (compiled(f) for f in self.functions)
        self.Q, self.R = (np.diag(d) for d in base_weights(tuning))  # before the penalties

    def reset(self, context: ControlContext) -> None:
        """Forget the previous ARE solution, command and slips (the next step starts cold)."""
        self.P: np.ndarray | None = None
        self.u_prev = np.zeros(Input.size())
        self.kappa = np.zeros(4)  # the previous sample's operating-point slips
        # the arguments and results of the last step when the step Function made it (not on a
        # restart): what code generation records to replay through the generated C
        self.last_call: tuple[list, list] | None = None

    def deployment(self) -> Deployment:
        """The step for code generation: the ``sdre_step`` Function this controller runs."""
        inputs = ports(
            "z",
            torque_port("u_prev", "previous command (the SDC operating point)"),
            Port("kappa_prev", "-", "previous operating-point wheel slips (Newton start)"),
            Port("P_prev", "-", "previous ARE solution, 5 x 5 column-major (warm start)"),
            *REFERENCE,
        )
        outputs = (
            torque_port("torques", "command, within 0 and the hard bounds"),
            Port(
                "P",
                "-",
                f"ARE solution after {self.tuning.kleinman_iterations} "
                "Newton-Kleinman steps, 5 x 5 column-major; feed back as P_prev",
            ),
            Port("kappa", "-", "operating-point wheel slips fr1r, fr1l, fr2r, fr2l"),
            Port("residual", "-", "relative ARE residual; above 1e-6 restart P from P_init"),
            Port("clipped", "-", "number of inputs the hard bounds clipped"),
            Port("target_v", "m/s", "steady target's lateral velocity"),
            Port("target_r", "rad/s", "steady target's yaw rate"),
            Port("A_cl", "1/s", "closed-loop matrix A - B K, 5 x 5 column-major"),
        )
        return Deployment(
            "sdre",
            self.functions.step,
            inputs,
            outputs,
            "SDRE braking controller (Jansen et al.): SDC model, penalised weights, "
            f"{self.tuning.kleinman_iterations} warm-started Newton-Kleinman steps, steady "
            "target, u = u_s - K (z - z_s), clipped to the hard bounds",
            tolerance=1e-9,
            memory={"P": "P_prev", "kappa": "kappa_prev", "torques": "u_prev"},
        )

    def operating_point(self, z: np.ndarray, reference: Reference) -> dict[str, np.ndarray]:
        """A, B (per torque unit), w, the penalised weights (diagonals q, r and Q = diag(q)), and
        the motor limit [N m] at z and the previous command."""
        args = (z, self.u_prev, self.kappa, reference.delta, reference.mu, reference.r_des,
                reference.charge_power_limit)  # fmt: skip
        names = ("A", "B", "w", "q", "r", "limit", "kappa")
        point = {k: np.asarray(v) for k, v in zip(names, self._point(*args), strict=True)}
        return point | {"Q": np.diag(point["q"].ravel())}

    def gain(
        self, z: np.ndarray, reference: Reference
    ) -> tuple[np.ndarray, RiccatiSolution, dict[str, np.ndarray]]:
        """K (in torque units per SI state), the ARE solution by ``riccati_solver``, and the
        operating point."""
        pt = self.operating_point(z, reference)
        R = np.diag(pt["r"].ravel())
        sol = solve_are(self.tuning.riccati_solver, pt["A"], pt["B"], pt["Q"], R, self.P,
                        self.tuning.kleinman_iterations)  # fmt: skip
        return np.linalg.solve(R, pt["B"].T @ sol.P), sol, pt

    def _solve(self, z: np.ndarray, reference: Reference) -> tuple[list, RiccatiSolution]:
        """The step's outputs (torques, clipped, target v, r, A_cl) and the ARE solution."""
        ref = (reference.decel_cmd, reference.r_des, reference.beta_des)
        self.last_call = None
        if self.tuning.riccati_solver == "kleinman" and self.P is not None:
            args = [z, self.u_prev, self.kappa, self.P, reference.delta, reference.mu, *ref,
                    reference.charge_power_limit]  # fmt: skip
            out = [np.asarray(v) for v in self._step(*args)]
            torques, P, kappa, residual, *rest = out
            # the warm start must give a stabilising, converged P; else start again cold
            if residual.item() < RESTART_RESIDUAL and is_hurwitz(rest[-1]):
                self.last_call = (args, out)
                self.kappa = kappa.ravel()
                return [torques, *rest], RiccatiSolution(
                    P, self.tuning.kleinman_iterations, residual.item(), False
                )
            self.P = None
        _, sol, pt = self.gain(z, reference)
        self.kappa = pt["kappa"].ravel()
        point = [pt[k] for k in ("A", "B", "w", "q", "r", "limit")]
        out = self._law(*point, sol.P, z, *ref)
        return [np.asarray(v) for v in out], sol

    def step(self, t: float, z: np.ndarray, reference: Reference) -> Command:
        """The SDRE law at this sample: the SDC model at the state, the ARE warm started from the
        previous sample, the steady target and the bounded feedback."""
        start = time.perf_counter_ns()
        out, sol = self._solve(z, reference)
        torques, clipped, target_v, target_r, _ = out
        torques = torques.ravel()
        self.P = sol.P
        self.u_prev = torques
        stats = {
            "riccati_residual": sol.residual,
            "clipped": clipped.item(),
            "riccati_restart": float(sol.restarted),
            "target_v": target_v.item(),
            "target_r": target_r.item(),
        }
        status = "restart" if sol.restarted else ("clipped" if clipped.item() else "ok")
        return Command(torques, time.perf_counter_ns() - start, sol.iterations, status, stats)
