"""Nonlinear MPC on the shared reduced model (Ólafsdóttir et al. 2012's approach to blending).

The optimal-control problem, built once per run from the shared model's CasADi expressions:

- multiple shooting over N intervals of ``dt``; states z_k = [u_f, v, r, phi, dphi] (scaled),
  torques u_k [kN m] and the four wheel slips kappa_k as decision variables per interval, the
  slips held over it; z_{k+1} = RK4 of :func:`models.reduced.reduced_functions` ``from_slips``;
- the quasi-static wheels as equality constraints, R F_x,i(z_k, kappa_k) + M_br,i + I_w du/R = 0
  (Appendix 1), so the solver, not an inner Newton loop, finds each wheel's slip; each slip is
  bounded by the pure-slip peak slip, which keeps every tyre inside its friction envelope;
- objective per interval: deceleration tracking (du + decel_cmd)^2, yaw-rate and side-slip
  tracking, minus the electrical power recovered (the motor's efficiency map), plus a price on
  friction torque and input-rate regularisation; the yaw-rate and side-slip envelopes are soft
  constraints with slacks priced by an exact (L1) penalty, so the problem is always feasible;
- bounds: 0 <= torques, friction torques <= the vehicle's ``max_friction_torque``, the motor's
  limit (its map and the battery's charge-power limit) on M_rb, all as simple bounds updated
  every call.

Solvers (``solver`` in the tuning): ``ipopt`` to convergence every sample (exact Hessian,
adaptive barrier), or ``rti``: the real-time iteration, one full SQP step per sample from the
shifted previous solution, with the Gauss-Newton Hessian of the least-squares terms (the energy
reward and the L1 prices enter through their gradient only) and each QP solved by CasADi's
active-set ``qrqp`` (``qp_solver``: or HPIPM on the QP in stage order, or DAQP on the QP
condensed onto the torques and slacks, :mod:`controllers.nmpc_condensed`, optionally with move
blocking: the ``*_condensed`` named tunings; the others solve the whole QP by qrqp). Iterated
(``rti_iterations``), the SQP converges to ipopt's KKT point: a fixed point of the step is one
whatever the Hessian. Both warm start from the shifted primal and dual solution; a failed solve
applies the shifted previous plan and is counted. With an iteration budget (``qp_max_iter``)
the RTI runs as the one Function of :mod:`controllers.nmpc_step`, whose KKT test of the QP's
result decides the fallback; the condensed route always does, compiled as its C package
compiles it (:mod:`models.generated_c`: DAQP warm started from the previous multipliers there),
so the Python controller runs the deployed code.
"""

from __future__ import annotations

import functools
import time
from typing import Any, Literal

import casadi as ca
import numpy as np
from pydantic import Field, PositiveInt, model_validator

from controllers.base import Command, ControlContext, Reference, Tuning
from controllers.deployment import Deployable, Deployment, Port, ports, torque_port
from controllers.nmpc_condensed import condensed_qp, stage_blocks
from controllers.nmpc_step import RtiQP, kkt_function, multiple_shooting_qp, rti_step_function
from models.build import CarModel
from models.compiled import compiled
from models.generated_c import LIBRARIES, compiled_step
from models.layout import Input, Reduced
from models.limits import KN, motor_torque_limit
from models.ocp import stage_functions

Z_SCALE = np.array([10.0, 1.0, 0.1, 0.05, 0.2])  # typical magnitudes of z, for conditioning
KAPPA_SCALE = 0.05
# HPIPM's "balance" preset; measured on the paper's scenario 2 (energy_rti): "speed" and
# "speed_abs" end 916 of 2000 QPs without converging (at a minimum step or the iteration limit,
# also with 50 iterations), "balance" and "robust" none, balance in fewer iterations (median 8,
# max 20) and without robust's slower LQ factorisations
HPIPM_OPTIONS: dict[str, Any] = {"mode": "balance"}


class NMPCTuning(Tuning):
    """Horizon, weights, envelopes and the solver of the NMPC."""

    horizon: int = Field(default=20, ge=2, le=100, description="shooting intervals N [-]")
    dt: float = Field(default=0.05, gt=0.0, le=0.5, description="interval length [s]")
    solver: Literal["ipopt", "rti"] = Field(
        default="ipopt",
        description="ipopt to convergence, or the real-time iteration (Gauss-Newton SQP "
        "steps on one QP each) [-]",
    )
    qp_solver: Literal["qrqp", "hpipm", "daqp"] = Field(
        default="qrqp",
        description="the RTI's QP solver: qrqp (CasADi's active set on the whole QP), hpipm "
        "(a Riccati interior point on the stage structure; the previous torques become states) "
        "or daqp (a dual active set on the QP condensed onto the torques and slacks, "
        "controllers.nmpc_condensed) [-]",
    )
    move_blocks: tuple[PositiveInt, ...] | None = Field(
        default=None,
        description="move blocking of the RTI's condensed QP (qp_solver daqp; ipopt ignores "
        "it): the intervals of each block over which the torques are held, from the start of "
        "the horizon, the last block lengthened or cut to end at the horizon, e.g. "
        "[1, 1, 1, 1, 1, 1, 6, 8]; none: every interval free [-]",
    )
    slack_blocks: tuple[PositiveInt, ...] | None = Field(
        default=None,
        description="the condensed QP's soft-envelope slacks held likewise, e.g. [20]: one "
        "yaw-rate and one side-slip slack for the whole horizon; none: as move_blocks [-]",
    )
    max_iter: int = Field(default=100, ge=0, description="ipopt iterations per sample [-]")
    tolerance: float = Field(default=1e-8, gt=0.0, description="ipopt's tol (its default) [-]")
    rti_iterations: int = Field(
        default=1, ge=1, description="SQP steps per sample (1: the real-time iteration) [-]"
    )
    rti_regularization: float = Field(
        default=1e-4, ge=0.0, description="added to the Gauss-Newton Hessian's diagonal [-]"
    )
    step_tolerance: float = Field(
        default=1e-10, gt=0.0, description="the RTI stops early below this step norm [-]"
    )
    qp_max_iter: int | None = Field(
        default=None,
        ge=1,
        description="the RTI's iteration budget per warm QP (qrqp's active-set or HPIPM's "
        "interior-point iterations); the controller then runs the one-Function step "
        "(controllers.nmpc_step) whose KKT test decides the fallback, the step the generated C "
        "runs; none: the solver's own limit and its success flag [-]",
    )
    # measured: qrqp reports success on a few QPs whose result misses the KKT conditions by up
    # to ~0.09 (a bound violated by 6e-4; paper scenario 2 near the end of braking, 0.057 in
    # tests/test_nmpc.py's run), the rest are at ~1e-11; 0.1 accepts all of qrqp's successes,
    # and also iterates a budget stopped short within it (benchmarks/nmpc_budget.py)
    kkt_tolerance: float = Field(
        default=0.1,
        gt=0.0,
        description="the largest KKT residual of an accepted RTI QP result (scaled variables) [-]",
    )
    # the deceleration is the driver's: tracked hard, so that the energy reward only chooses
    # how it is delivered, never asks for more braking than demanded
    w_decel: float = Field(
        default=1000.0, ge=0.0, description="weight on the deceleration error [1/(m/s^2)^2]"
    )
    w_yaw: float = Field(
        default=100.0, ge=0.0, description="weight on the yaw-rate error [1/(rad/s)^2]"
    )
    w_sideslip: float = Field(
        default=1.0, ge=0.0, description="weight on the lateral-speed error [1/(m/s)^2]"
    )
    w_energy: float = Field(
        default=1.0, ge=0.0, description="reward per recovered electrical power [1/(10 kW)]"
    )
    w_friction: float = Field(
        default=0.1, ge=0.0, description="price of friction-brake torque [1/(kN m)]"
    )
    w_rate: float = Field(
        default=1.0,
        ge=0.0,
        description="weight on the torque change between intervals [1/(kN m)^2]",
    )
    yaw_error_bound: float = Field(
        default=0.05, gt=0.0, description="soft bound on |r - r_des| [rad/s]"
    )
    sideslip_bound: float = Field(
        default=0.5, gt=0.0, description="soft bound on the lateral-speed error [m/s]"
    )
    w_slack: float = Field(
        default=1e3, gt=0.0, description="exact penalty per unit of slack [1/slack unit]"
    )

    @model_validator(mode="after")
    def _blocks_need_the_condensed_qp(self) -> NMPCTuning:
        for name in ("move_blocks", "slack_blocks"):
            blocks = getattr(self, name)
            if blocks is not None and self.solver == "rti" and self.qp_solver != "daqp":
                raise ValueError(
                    f"{name} {list(blocks)} blocks the condensed QP, which qp_solver 'daqp' "
                    f"solves; qp_solver '{self.qp_solver}' solves the whole QP (set {name} to "
                    f"null, or qp_solver to 'daqp')"
                )
        return self

    def blocks(self, name: Literal["move_blocks", "slack_blocks"]) -> tuple[int, ...]:
        """The block lengths ``name`` gives, ending at the horizon (see the field; slack blocks
        default to the move blocks, those to one block per interval)."""
        given = getattr(self, name) or (name == "slack_blocks" and self.move_blocks) or ()
        if not given:
            return (1,) * self.horizon
        starts = np.cumsum(given) - np.asarray(given)
        kept = [int(n) for n, start in zip(given, starts, strict=True) if start < self.horizon]
        return (*kept[:-1], self.horizon - sum(kept[:-1]))


def stage_terms(
    tu: NMPCTuning,
    point: ca.Function,
    z: Any,
    u: Any,
    kappa: Any,
    s: Any,
    u_last: Any,
    delta: Any,
    decel: Any,
    r_des: Any,
    v_des: Any,
    mu: Any,
) -> tuple[list[Any], list[Any], Any]:
    """One interval's terms of the OCP at z [SI], torques u and u_last [kN m], slips kappa [-],
    slacks s (MX or SX alike): its constraint rows (the quasi-static wheel residuals, then the
    soft yaw-rate and side-slip envelopes, bounded by :func:`envelope_bounds`), its least-squares
    residuals (deceleration, yaw rate, lateral speed, torque rate) and the rest of its cost (the
    energy reward and the friction and slack prices, which the RTI takes by gradient only)."""
    qs, du, power = point(z, u, kappa, delta, mu)
    yaw_err = z[Reduced.r] - r_des
    v_err = z[Reduced.v] - v_des
    rows = [qs, yaw_err - s[0], -yaw_err - s[0], v_err - s[1], -v_err - s[1]]
    residuals = [
        np.sqrt(tu.dt * tu.w_decel) * (du + decel),
        np.sqrt(tu.dt * tu.w_yaw) * yaw_err,
        np.sqrt(tu.dt * tu.w_sideslip) * v_err,
        np.sqrt(tu.w_rate) * (u - u_last),
    ]
    rest = tu.dt * (
        -tu.w_energy * power / 1e4 + tu.w_friction * ca.sum1(u[:4]) + tu.w_slack * ca.sum1(s)
    )
    return rows, residuals, rest


def envelope_bounds(tu: NMPCTuning) -> tuple[list[float], list[float]]:
    """Lower and upper bounds of :func:`stage_terms`' rows: the wheel residuals = 0, each
    envelope row <= its bound (the slack makes it soft)."""
    lower = [0.0] * 4 + [-ca.inf] * 4
    upper = [0.0] * 4 + [tu.yaw_error_bound] * 2 + [tu.sideslip_bound] * 2
    return lower, upper


class NMPC(Deployable):
    """Multiple-shooting NMPC; one solver built at construction, warm started every sample."""

    def __init__(self, car: CarModel, tuning: NMPCTuning) -> None:
        self.car, self.tuning = car, tuning
        # DAQP is a dense solver: its QP is the condensed one, and its real-time iteration runs
        # as the package's C (DAQP warm started there only)
        self.condensed = tuning.qp_solver == "daqp" and tuning.solver == "rti"
        self.runs_c = self.condensed and tuning.rti_iterations == 1
        self._build()
        if self.runs_c:
            self.compiled_step  # noqa: B018  (compiled now: not in the first sample's time)

    def _build(self) -> None:
        tu = self.tuning
        step, point = stage_functions(self.car, tu.dt)
        N = tu.horizon
        nz, nu, nk, ns = 5, 5, 4, 2
        # hpipm needs a Hessian block-diagonal per stage: the input-rate term's u_{k-1} is then
        # a state (lifted), and each stage's dynamics rows come before its other rows
        lifted = tu.qp_solver == "hpipm"
        nx = nz + nu if lifted else nz  # one stage's state block: z_k (and u_{k-1})
        per = nu + nk + ns + nx  # one interval's block: u_k, kappa_k, slacks, x_{k+1}
        w = ca.MX.sym("w", nx + N * per)
        par = ca.MX.sym("p", 5 + nu)  # delta, decel, r_des, v_des, mu, u_prev
        delta, decel, r_des, v_des, mu = (par[i] for i in range(5))
        scale = ca.DM(Z_SCALE)
        # the objective is sum(residuals^2) + rest: the residuals give RTI its Gauss-Newton
        # Hessian, the rest (energy reward, friction and slack prices) only its gradient
        residuals: list[Any] = []
        rest: Any = 0.0
        # x_0 is pinned by its bounds (lbx = ubx); a second, equal row would make the QP's
        # active constraints dependent
        g: list[Any] = []
        lbg: list[float] = []
        ubg: list[float] = []
        z_k = w[:nz] * scale
        u_last = w[nz:nx] if lifted else par[5:]
        lb_rows, ub_rows = envelope_bounds(tu)  # every interval's
        for k in range(N):
            base = nx + k * per
            u_k = w[base : base + nu]
            kappa_k = w[base + nu : base + nu + nk] * KAPPA_SCALE
            s_k = w[base + nu + nk : base + nu + nk + ns]
            z_next = w[base + nu + nk + ns : base + nu + nk + ns + nz] * scale
            rows, stage_residuals, stage_rest = stage_terms(
                tu, point, z_k, u_k, kappa_k, s_k, u_last, delta, decel, r_des, v_des, mu
            )
            residuals += stage_residuals
            rest += stage_rest
            dynamics = [z_next - step(z_k, kappa_k, delta, mu)]
            u_last = u_k
            if lifted:
                u_last = w[base + per - nu : base + per]
                dynamics.append(u_last - u_k)
            stage = [(rows, lb_rows, ub_rows), (dynamics, [0.0] * nx, [0.0] * nx)]
            for rows_k, lb_k, ub_k in reversed(stage) if lifted else stage:
                g += rows_k
                lbg += lb_k
                ubg += ub_k
            z_k = z_next
        res, G = ca.vertcat(*residuals), ca.vertcat(*g)
        J = ca.sumsqr(res) + rest
        self.sizes = (nx, nu, nk, ns, per, N)
        if tu.solver == "ipopt":
            opts: dict[str, Any] = {
                "ipopt.print_level": 0,
                "print_time": False,
                "ipopt.sb": "yes",
                "ipopt.max_iter": tu.max_iter,
                "ipopt.tol": tu.tolerance,
                "ipopt.warm_start_init_point": "yes",
                # measured: the adaptive barrier update halves the warm-started iterations
                # (38 -> 18 at N = 20) and SX expansion cuts each by ~30 %
                "ipopt.mu_strategy": "adaptive",
                "expand": True,
            }
            nlp = {"x": w, "p": par, "f": J, "g": G}
            self.solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
        else:
            self._build_qp(w, par, res, J, G, step, point)
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        self.prepare = self._prepare_function()

    def _build_qp(
        self, w: Any, par: Any, res: Any, J: Any, G: Any, step: ca.Function, point: ca.Function
    ) -> None:
        """The RTI's QP data (``qp_data``, compiled as ``_qp_data``), its solvers and KKT
        test: the multiple-shooting QP (residuals ``res``, objective ``J``, rows ``G`` of the
        plan ``w``), or the condensed one."""
        tu = self.tuning
        nx, nu, _, _, per, N = self.sizes
        nz = Reduced.size()
        if self.condensed:
            blocks = stage_blocks(
                lambda z, u, kappa, s, u_last, p: stage_terms(tu, point, z, u, kappa, s, u_last,
                                                              *(p[i] for i in range(5))),
                step, Z_SCALE, KAPPA_SCALE,
            )  # fmt: skip
            lbx, ubx = ca.MX.sym("lbx", w.numel()), ca.MX.sym("ubx", w.numel())
            qp = condensed_qp(blocks, w, par, lbx, ubx, tu.blocks("move_blocks"),
                              tu.blocks("slack_blocks"), envelope_bounds(tu),
                              tu.rti_regularization)  # fmt: skip
            self.qp_data = ca.Function("nmpc_condensed_qp", [w, par, lbx, ubx], list(qp),
                                       ["w", "p", "lbx", "ubx"], list(RtiQP._fields))  # fmt: skip
            # compiled where the Python SQP needs it (rti_iterations > 1, the tests): the
            # real-time iteration runs the compiled step, which has these data inside
            self._qp_data: ca.Function | None = None
            sparsity = {"h": self.qp_data.sparsity_out(0), "a": self.qp_data.sparsity_out(2)}
        else:
            jac_res = ca.jacobian(res, w)
            # the lifted torques are not regularised: eliminated through u_next = u_k, the
            # lifted QP is then the unlifted one exactly
            regularised = np.ones(w.numel())
            if nx > nz:  # lifted
                regularised[nz:nx] = 0.0
                for k in range(N):
                    regularised[nx + k * per + per - nu : nx + (k + 1) * per] = 0.0
            hessian = 2 * ca.mtimes(jac_res.T, jac_res) + ca.diag(
                tu.rti_regularization * regularised
            )
            self.qp_data = ca.Function(
                "nmpc_qp_data", [w, par], [hessian, ca.gradient(J, w), G, ca.jacobian(G, w)]
            )
            # the linearisation (RK4 and its derivatives) is most of a Python RTI step in
            # CasADi's virtual machine; compiled once, cached by its source (measured at N = 20:
            # 2.8 ms -> 0.33 ms per call; 1.5 MB of C, gcc -O1 in ~10 s, -O2 in ~18 s and no
            # faster)
            self._qp_data = compiled(self.qp_data, "-O1")
            sparsity = {"h": self.qp_data.sparsity_out(0), "a": self.qp_data.sparsity_out(3)}
        n_rows = len(envelope_bounds(tu)[0])  # one stage's rows besides its dynamics
        self.qp, self.qp_cold = self._qp_solvers(sparsity, nx, per - nx, n_rows)
        self.kkt = kkt_function(sparsity["h"], sparsity["a"])

    def _qp_solvers(
        self, sparsity: dict[str, ca.Sparsity], nx: int, n_stage: int, n_rows: int
    ) -> tuple[ca.Function, Any]:
        """The RTI's QP solver and, with a budget, the cold start's (the budget applies to the
        warm QPs only; a cold start keeps the solver's own limit). ``n_stage``: one stage's
        decisions besides its state, ``n_rows``: its rows besides the dynamics (HPIPM's
        structure)."""
        tu, N = self.tuning, self.tuning.horizon

        def solver(name: str, limit: int | None) -> ca.Function:
            opts: dict[str, Any] = {"error_on_fail": False}
            if tu.qp_solver == "qrqp":
                opts |= {"print_iter": False, "print_header": False, "print_info": False}
                opts |= {"max_iter": limit} if limit else {}
            elif tu.qp_solver == "daqp":
                opts |= {"daqp": {"iter_limit": limit}} if limit else {}
            else:
                # the stage structure, given rather than detected: [x_0, u_0, x_1, ..., x_N]
                budget = {"iter_max": limit} if limit else {}
                opts |= {"N": N, "nx": [nx] * (N + 1), "nu": [n_stage] * N + [0],
                         "ng": [n_rows] * N + [0], "hpipm": HPIPM_OPTIONS | budget}  # fmt: skip
            return ca.conic(name, tu.qp_solver, sparsity, opts)

        cold = solver("nmpc_qp_cold", None) if tu.qp_max_iter is not None else None
        return solver("nmpc_qp", tu.qp_max_iter), cold

    def _prepare_function(self) -> ca.Function:
        """``nmpc_prepare``: bounds, parameters and the initial guess for one sample.

        The guess is the previous plan shifted one interval (z_1 becomes z_0, the last interval
        repeated) or, before the first solve, the measured state held with zero inputs; x0 is
        it within the bounds with the measured z_0 (ipopt's start), x0_rti keeps the predicted
        z_0 (RTI linearises there; the measurement enters through the bounds)."""
        car = self.car
        nx, nu, nk, ns, per, N = self.sizes
        nz = Reduced.size()
        z, u_prev = ca.SX.sym("z", nz), ca.SX.sym("u_prev", nu)
        delta, decel, r_des = ca.SX.sym("delta"), ca.SX.sym("decel"), ca.SX.sym("r_des")
        beta_des, charge, mu = ca.SX.sym("beta_des"), ca.SX.sym("charge_limit"), ca.SX.sym("mu")
        x_prev, initialised = ca.SX.sym("x_prev", nx + N * per), ca.SX.sym("initialised")
        u_f = z[Reduced.u_f]
        omega = u_f / car.params.vehicle.R
        limit = motor_torque_limit(omega, car.powertrain.regen_limit(omega), charge)
        peak = car.vehicle.tyre.peak_slips(mu)[0] / KAPPA_SCALE
        inf = ca.DM.inf
        lo = ca.vertcat(ca.DM.zeros(nu), -peak * ca.DM.ones(nk), ca.DM.zeros(ns),
                        0.1 / Z_SCALE[0], -inf(nx - 1))  # fmt: skip  # the car keeps moving
        hi = ca.vertcat(ca.DM.ones(4) * car.params.vehicle.max_friction_torque / KN, limit / KN,
                        peak * ca.DM.ones(nk), inf(ns), inf(nx))  # fmt: skip
        # the measured state (and, lifted, the previous command)
        state = ca.vertcat(z / ca.DM(Z_SCALE), u_prev[: nx - nz] / KN)
        lbx = ca.vertcat(state, ca.repmat(lo, N, 1))
        ubx = ca.vertcat(state, ca.repmat(hi, N, 1))
        blocks = x_prev[nx:]
        shifted = ca.vertcat(blocks[per - nx : per], blocks[per:], blocks[(N - 1) * per :])
        cold = ca.vertcat(state, ca.repmat(ca.vertcat(ca.DM.zeros(per - nx), state), N, 1))
        guess = ca.if_else(initialised > 0.5, shifted, cold)
        x0 = ca.fmin(ca.fmax(guess, lbx), ubx)
        x0_rti = ca.vertcat(guess[:nx], x0[nx:])
        par = ca.vertcat(delta, decel, r_des, u_f * ca.tan(beta_des), mu, u_prev / KN)
        names = ["z", "delta", "decel", "r_des", "beta_des", "charge_limit", "mu", "u_prev",
                 "x_prev", "initialised"]  # fmt: skip
        return ca.Function(
            "nmpc_prepare",
            [z, delta, decel, r_des, beta_des, charge, mu, u_prev, x_prev, initialised],
            [x0, x0_rti, lbx, ubx, par, limit],
            names,
            ["x0", "x0_rti", "lbx", "ubx", "par", "limit"],
        )

    @functools.cached_property
    def rti_step(self) -> ca.Function:
        """The real-time iteration as one Function (:mod:`controllers.nmpc_step`): what the
        generated C runs, and with ``qp_max_iter`` what :meth:`step` runs."""
        return rti_step_function(
            self.prepare, self._qp_of(), self.qp, self.qp_cold, self.sizes,
            self.car.params.vehicle.max_friction_torque, self.tuning.kkt_tolerance,
            restart=self.condensed,
        )  # fmt: skip

    @functools.cached_property
    def compiled_step(self) -> ca.Function:
        """:attr:`rti_step` as the C package compiles it (the fixes of :mod:`models.generated_c`:
        DAQP warm started from the previous multipliers, its iteration limit, a judged flag), so
        that the Python controller runs the package's code; compiled once, cached by source."""
        return compiled_step(self.rti_step, *self._c_fixes(), optimisation="-O1")

    def _c_fixes(self) -> tuple[tuple[str, ...], dict[str, int], tuple[str, ...]]:
        """What the step's C needs beside CasADi's generation: the QP solvers whose flag the
        step judges, a DAQP solver's iteration limit, the casadi wheel's libraries it links."""
        tu = self.tuning
        judged = tuple(f.name() for f in (self.qp, self.qp_cold) if f is not None)
        limits = {self.qp.name(): tu.qp_max_iter} if self.condensed and tu.qp_max_iter else {}
        return judged, limits, LIBRARIES.get(tu.qp_solver, ())

    def _qp_of(self) -> Any:
        """The RTI's QP as MX expressions of (plan, par, lbx, ubx), for :attr:`rti_step`."""
        if self.condensed:
            return lambda x, par, lbx, ubx: RtiQP(*self.qp_data(x, par, lbx, ubx))
        return multiple_shooting_qp(self.qp_data, self.lbg, self.ubg)

    def reset(self, context: ControlContext) -> None:
        """Forget the previous plan and its multipliers (the next step starts cold)."""
        self.last_call: tuple[list, list] | None = None
        self.x_prev: np.ndarray | None = None
        self.lam_x: np.ndarray | None = None
        self.lam_g: np.ndarray | None = None
        self.u_prev = np.zeros(Input.size())
        self.failures = 0
        self.diverged = False  # the last RTI found the plan outside the model's domain

    def _budgeted(self, start: int, args: list, initialised: bool) -> Command:
        """One real-time iteration through :attr:`rti_step` (the generated C's code; the
        condensed QP's: :attr:`compiled_step`, the C itself), its QP within the ``qp_max_iter``
        budget; a fallback is the step's own. Its ``iterations``: those of the QP solver the
        step ran (the budgeted one when warm, else the cold start's), read from that solver's
        statistics (none from the compiled step, nor from DAQP)."""
        if self.condensed:
            out, iterations = self.compiled_step(*args), 0
        else:
            out = self.rti_step(*args)
            ran = self.qp if initialised else self.qp_cold
            iterations = int(ran.stats().get("iter_count", 0))
        torques, x, lam_x, lam_g, kept, slack, fallback, residual = (
            np.asarray(v).ravel() for v in out
        )
        status = "ok"
        if fallback[0] > 0.5:
            self.failures += 1
            status = "fallback"
        self.x_prev = x if kept[0] > 0.5 else None
        self.lam_x, self.lam_g = lam_x, lam_g
        self.last_call = (args, [torques, x, lam_x, lam_g, kept, slack, fallback, residual])
        self.u_prev = torques
        info = {"failures": float(self.failures), "slack_yaw": float(slack[0]),
                "slack_sideslip": float(slack[1]), "fallback": float(fallback[0]),
                "kkt_residual": float(residual[0])}  # fmt: skip
        return Command(torques, time.perf_counter_ns() - start, iterations, status, info)

    def _ipopt(self, x0, par, lbx, ubx):
        args = {"x0": x0, "p": par, "lbx": lbx, "ubx": ubx, "lbg": self.lbg, "ubg": self.ubg}
        if self.lam_x is not None:
            args |= {"lam_x0": self.lam_x, "lam_g0": self.lam_g}
        sol = self.solver(**args)
        stats = self.solver.stats()
        x, lam_x, lam_g = (np.asarray(sol[k]).ravel() for k in ("x", "lam_x", "lam_g"))
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(x)))
        return x, lam_x, lam_g, ok, int(stats.get("iter_count", 0))

    def _rti(self, x0, par, lbx, ubx):
        """``rti_iterations`` full SQP steps with the Gauss-Newton Hessian, each a QP in the
        step d: min 1/2 d'Hd + grad'd, lbg <= g + A d <= ubg, lbx <= x + d <= ubx. Returns the
        plan, its multipliers, success, the SQP steps taken and the QPs' active-set iterations
        (the step's ``iterations``: what its cost grows with).

        The first linearisation is at the shifted plan, whose z_0 is the predicted state, so it
        needs no measurement (preparation); the measured z_0 enters through the bounds on d
        (feedback). The two phases' times of the first iteration are in ``self.phase_ns``.
        """
        x = x0.copy()
        qp_iterations = 0  # the active-set iterations of this sample's QPs (its cost driver)
        lam_x, lam_g = self._memory()[1:] if self.lam_x is None else (self.lam_x, self.lam_g)
        self.phase_ns = [0, 0]
        self.diverged = False
        for iteration in range(1, self.tuning.rti_iterations + 1):
            start = time.perf_counter_ns()
            qp = self._qp_at(x, par, lbx, ubx)
            prepared = time.perf_counter_ns()
            if qp.nans > 0:  # the plan left the model's domain: no QP to solve
                self.diverged = True
                return x, lam_x, lam_g, False, iteration, qp_iterations
            sol = self.qp(h=qp.H, g=qp.g, a=qp.A, lba=qp.lba, uba=qp.uba, lbx=qp.lbd,
                          ubx=qp.ubd, lam_x0=lam_x, lam_a0=lam_g)  # fmt: skip
            if iteration == 1:
                self.phase_ns = [prepared - start, time.perf_counter_ns() - prepared]
            stats = self.qp.stats()
            qp_iterations += max(int(stats.get("iter_count", 0)), 0)  # daqp reports -1
            if iteration == 1:  # the residual the generated step reports
                self.residual = float(self.kkt(qp.H, qp.A, qp.g, sol["x"], sol["lam_x"],
                                               sol["lam_a"], qp.lba, qp.uba, qp.lbd,
                                               qp.ubd))  # fmt: skip
            if not stats["success"]:
                return x, lam_x, lam_g, False, iteration, qp_iterations
            d = np.asarray(sol["x"]).ravel()
            x = x + (d if qp.S is None else qp.S @ d + qp.c)
            lam_x, lam_g = np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_a"]).ravel()
            if np.max(np.abs(d)) < self.tuning.step_tolerance:
                break
        return x, lam_x, lam_g, bool(np.all(np.isfinite(x))), iteration, qp_iterations

    def _qp_at(self, x: np.ndarray, par: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> RtiQP:
        """The RTI's QP at the plan ``x`` (compiled data, numbers)."""
        if self.condensed:
            if self._qp_data is None:
                self._qp_data = compiled(self.qp_data, "-O1")
            H, g, A, *vectors, S, c, nans = self._qp_data(x, par, lbx, ubx)
            lba, uba, lbd, ubd = (np.asarray(v).ravel() for v in vectors)
            return RtiQP(H, g, A, lba, uba, lbd, ubd, S.sparse(),
                         np.asarray(c).ravel(), float(nans))  # fmt: skip
        assert self._qp_data is not None  # compiled at build for the multiple-shooting QP
        H, grad, g, A = self._qp_data(x, par)
        g = np.asarray(g).ravel()
        nans = float(np.sum(~np.isfinite(g)))
        return RtiQP(H, grad, A, self.lbg - g, self.ubg - g, lbx - x, ubx - x, None, None, nans)

    def _memory(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The plan and multipliers of a cold start (zeros of their sizes)."""
        nx, _, _, _, per, N = self.sizes
        n_lam_x, n_lam_g = nx + N * per, self.lbg.size
        if self.tuning.solver == "rti":  # the QP's multipliers (the condensed QP's are fewer)
            n_lam_x, n_lam_g = (self.qp.sparsity_in(k).numel() for k in ("lam_x0", "lam_a0"))
        return np.zeros(nx + N * per), np.zeros(n_lam_x), np.zeros(n_lam_g)

    def deployment(self) -> Deployment:
        """The real-time iteration for code generation: ``nmpc_rti_step`` = prepare, the
        Gauss-Newton QP data, one QP solve (``qp_solver``), its KKT test, the torques (needs
        ``solver: rti``)."""
        if self.tuning.solver != "rti" or self.tuning.rti_iterations != 1:
            raise ValueError("code generation is for the real-time iteration: solver rti, "
                             "rti_iterations 1")  # fmt: skip
        nx, _, _, _, per, N = self.sizes
        step = self.rti_step
        n_w = nx + N * per
        state = "z" if nx == Reduced.size() else "z and the previous torques"
        plan = f"{n_w} (x_0, then per interval u, kappa, slacks, x_next; x: {state}; scaled)"
        inputs = ports(
            "z",
            "delta",
            "decel",
            "r_des",
            "beta_des",
            "charge_limit",
            "mu",
            torque_port("u_prev", "previous command (input-rate term)"),
            Port("x_prev", "-", f"previous plan, {plan}"),
            Port("initialised", "-", "0 before the first solve (cold start), else 1"),
            Port("lam_x_prev", "-", "previous bound multipliers"),
            Port("lam_g_prev", "-", "previous constraint multipliers"),
        )
        outputs = (
            torque_port("torques", "command, within the bounds"),
            Port("x", "-", f"the plan after one SQP step, {plan}"),
            Port("lam_x", "-", "bound multipliers"),
            Port("lam_g", "-", "constraint multipliers"),
            Port("initialised_next", "-", "1: feed back as initialised"),
            Port("slack", "rad/s, m/s", "soft-envelope slacks (yaw-rate error, side slip)"),
            Port(
                "fallback",
                "-",
                "1: the QP's result failed the KKT test, the shifted plan "
                "was applied (controllers.nmpc_step)",
            ),
            Port("kkt_residual", "-", "the KKT residual of the QP's result"),
        )
        memory = {"torques": "u_prev", "x": "x_prev", "lam_x": "lam_x_prev",
                  "lam_g": "lam_g_prev", "initialised_next": "initialised"}  # fmt: skip
        tu = self.tuning
        solver = {"qrqp": "CasADi's qrqp (active set)", "hpipm": "HPIPM (Riccati interior point)",
                  "daqp": "DAQP (dual active set)"}  # fmt: skip
        budget = f", at most {tu.qp_max_iter} iterations when warm" if tu.qp_max_iter else ""
        form = ", condensed onto the torques and slacks" if self.condensed else ""
        summary = (
            f"NMPC real-time iteration, horizon {N} x {tu.dt:g} s: one Gauss-Newton SQP "
            f"step on the shifted plan, its QP{form} by {solver[tu.qp_solver]}{budget}"
        )
        judged, limits, libraries = self._c_fixes()
        return Deployment("nmpc", step, inputs, outputs, summary, 1e-6, memory, libraries,
                          judged, limits)  # fmt: skip

    def step(self, t: float, z: np.ndarray, reference: Reference) -> Command:
        """Solve the horizon's OCP (ipopt, or one RTI step) warm started from the shifted plan; its
        first torques."""
        start = time.perf_counter_ns()
        nx, nu, nk, ns, _, _ = self.sizes
        initialised = self.x_prev is not None
        memory = [self.x_prev, self.lam_x, self.lam_g] if initialised else list(self._memory())
        ref = reference
        args = [z, ref.delta, ref.decel_cmd, ref.r_des, ref.beta_des, ref.charge_power_limit,
                ref.mu, self.u_prev, memory[0], float(initialised)]  # fmt: skip
        if self.runs_c or (self.tuning.solver == "rti" and self.tuning.qp_max_iter is not None):
            return self._budgeted(start, args + memory[1:], initialised)
        x0, x0_rti, lbx, ubx, par, limits = (np.asarray(v).ravel() for v in self.prepare(*args))
        limit = float(limits[0])
        self.last_parameters, self.last_bounds = par, (lbx, ubx)
        sqp_steps = 0
        if self.tuning.solver == "ipopt":
            x, lam_x, lam_g, ok, iterations = self._ipopt(x0, par, lbx, ubx)
        else:
            x, lam_x, lam_g, ok, sqp_steps, iterations = self._rti(x0_rti, par, lbx, ubx)
        status = "ok"
        self.last_call = None
        if ok:
            self.x_prev = x
            self.lam_x, self.lam_g = lam_x, lam_g
            u = x[nx : nx + nu] * KN
        else:
            self.failures += 1
            status = "fallback"
            # the shifted plan, kept (as rti_step_function's fallback; the condensed QP's
            # restarts: the previous command, the next step cold)
            kept = initialised and not self.condensed
            u = x0[nx : nx + nu] * KN if kept else self.u_prev
            # a plan whose model went non-finite is dropped: the next step starts cold
            self.x_prev = x0 if kept and not self.diverged else None
        u = np.clip(u, 0.0, np.r_[np.full(4, self.car.params.vehicle.max_friction_torque), limit])
        slack = x[nx + nu + nk : nx + nu + nk + ns] if ok else np.zeros(ns)
        if ok and self.tuning.solver == "rti" and self.tuning.rti_iterations == 1:
            self.last_call = (args + memory[1:],
                              [u, x, lam_x, lam_g, np.ones(1), slack, np.zeros(1),
                               np.array([self.residual])])  # fmt: skip
        self.u_prev = u
        info = {
            "failures": float(self.failures),
            "slack_yaw": float(slack[0]),
            "slack_sideslip": float(slack[1]),
        }
        if self.tuning.solver == "rti":
            info |= {
                "preparation_us": self.phase_ns[0] / 1e3,
                "feedback_us": self.phase_ns[1] / 1e3,
                "sqp_steps": float(sqp_steps),
            }
        return Command(u, time.perf_counter_ns() - start, iterations, status, info)
