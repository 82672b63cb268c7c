"""Nonlinear MPC on the shared reduced model (Ólafsdóttir et al. 2012's approach to blending):
the controller, its solvers and its one step.

The problem (:mod:`controllers.nmpc.ocp`): multiple shooting over N intervals of ``dt``, the
quasi-static wheels as equality rows, each slip bounded by the pure-slip peak slip, deceleration,
yaw-rate and side-slip tracking minus the electrical power recovered plus a price on friction
torque and input-rate regularisation, the soft envelopes priced by an exact (L1) penalty; the
plan's layout in :mod:`controllers.nmpc.layout`, one sample's bounds and guess in
:mod:`controllers.nmpc.prepare`. With ``prediction: wheels`` the wheel speeds are states with
their dynamics instead (docs/nmpc.md; ipopt only), from the wheel speeds the car measures.

Solvers (``solver`` in the tuning): ``ipopt`` to convergence every sample (exact Hessian,
adaptive barrier), or ``rti``: the real-time iteration, one full SQP step per sample from the
shifted previous solution, with the Gauss-Newton Hessian of the least-squares terms (the energy
reward and the L1 prices enter through their gradient only) on one of three QP forms
(``qp_solver``): the whole QP by CasADi's active-set ``qrqp`` (:mod:`controllers.nmpc.qp_whole`,
the named tunings'), the lifted one by HPIPM (:mod:`controllers.nmpc.qp_lifted`) or the one
condensed onto the motor torque, slips and slacks by DAQP (:mod:`controllers.nmpc.qp_condensed`,
the friction torques the wheel equations' explicit outputs; optionally move blocked: the
``*_condensed`` named tunings). Iterated (``rti_iterations``), the SQP
converges to ipopt's KKT point: a fixed point of the step is one whatever the Hessian. Both warm
start from the shifted primal and dual solution. With an iteration budget (``qp_max_iter``) the
RTI runs as the one Function of :mod:`controllers.nmpc.step`, whose KKT test of the QP's result
decides the fallback; the condensed route always does, compiled as its C package compiles it
(:mod:`models.generated_c`: DAQP warm started from the previous multipliers there), so the
Python controller runs the deployed code. Every route ends in one
:class:`controllers.nmpc.step.StepResult` and falls back by one rule
(:func:`controllers.nmpc.step.fallback_rule`), counted.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from controllers.base import Command, ControlContext, Reference
from controllers.deployment import Deployable, Deployment, Port, ports, torque_port
from controllers.nmpc import qp_condensed, qp_lifted, qp_whole
from controllers.nmpc.ocp import OCP, build_ocp
from controllers.nmpc.prepare import prepare_function
from controllers.nmpc.qp_form import QPForm
from controllers.nmpc.step import StepResult, fallback_rule, kkt_function, rti_step_function
from controllers.nmpc.tuning import NMPCTuning
from models.build import CarModel
from models.generated_c import LIBRARIES, compiled_step
from models.layout import Input
from models.limits import KN

# the QP form each qp_solver solves, built by one signature
QP_FORMS: dict[str, Callable[[OCP, NMPCTuning], QPForm]] = {
    "qrqp": qp_whole.build, "hpipm": qp_lifted.build, "daqp": qp_condensed.build,
}  # fmt: skip
# the single-precision build's agreement with double on its trace, each result on its vector's
# scale: its QP is solved to float's resolution (DAQP's primal tolerance 1e-4 there,
# models.generated_c); measured on energy_rti_condensed's trace: 6.3e-4 at most (1.6e-3 at the
# slacks' curvature of 1)
FLOAT_TOLERANCE = 2e-3
# gcc's optimisation of the condensed step's C where Python runs it: 9 MB of straight-line
# code, which gcc -O2 compiles in about 4 minutes and -O0 in 20 s (measured); without
# -ffast-math gcc reorders no floating-point operation at any level, so it computes what the
# package (-O2) computes, and its speed matters only to closed loops run from Python
CONDENSED_OPTIMISATION = "-O0"
# the steady cruise whose QP's working set a cold sample of the condensed QP starts from: speed
# [m/s] (100 km/h, the paper's) and friction [-]; no demand, no steer (only which bounds are
# active matters: those of zero torques)
CRUISE = (100.0 / 3.6, 0.5)
CRUISE_CHARGE_LIMIT = 1e6  # [W] above the motor's map: the map limits
FLOAT_UNCHECKED = {
    "lam_x": "the QP's multipliers are not unique where its active constraints are dependent; "
    "they are the next sample's warm start, whose effect is judged in that sample's results",
    "lam_g": "as lam_x",
    "kkt_residual": "computed in float's own rounding (up to 0.06 of the 0.1 it is tested "
    "against, where double's is 1e-6); the decision on it, fallback, is judged",
}


def ipopt_solver(ocp: OCP, tu: NMPCTuning) -> ca.Function:
    """ipopt on the whole NLP of ``ocp``, warm started, to ``tu``'s tolerance."""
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
    nlp = {"x": ocp.w, "p": ocp.par, "f": ocp.J, "g": ocp.G}
    return ca.nlpsol("nmpc", "ipopt", nlp, opts)


class NMPC(Deployable):
    """Multiple-shooting NMPC; one solver built at construction, warm started every sample."""

    def __init__(self, car: CarModel, tuning: NMPCTuning) -> None:
        self.car, self.tuning = car, tuning
        rti = tuning.solver == "rti"
        # DAQP is a dense solver: its QP is the condensed one, and its real-time iteration runs
        # as the package's C (DAQP warm started there only)
        self.condensed = rti and tuning.qp_solver == "daqp"
        self.runs_c = self.condensed and tuning.rti_iterations == 1
        # HPIPM needs a Hessian block-diagonal per stage: the previous torques lifted
        self.ocp = build_ocp(car, tuning, lifted=rti and tuning.qp_solver == "hpipm")
        self.plan = self.ocp.layout
        self.lbg, self.ubg = self.ocp.lbg, self.ocp.ubg
        self.prepare = prepare_function(car, self.plan)
        if not rti:
            self.solver = ipopt_solver(self.ocp, tuning)
        else:
            self.form = QP_FORMS[tuning.qp_solver](self.ocp, tuning)
            # a budget applies to the warm QPs only: a cold start keeps the solver's own limit
            self.qp = self.form.conic("nmpc_qp", tuning.qp_max_iter)
            self.qp_cold = (self.form.conic("nmpc_qp_cold", None)
                            if tuning.qp_max_iter is not None else None)  # fmt: skip
            self.kkt = kkt_function(self.form.sparsity["h"], self.form.sparsity["a"])
        if self.runs_c:
            self.compiled_step  # noqa: B018  (compiled now: not in the first sample's time)

    @functools.cached_property
    def rti_step(self) -> ca.Function:
        """The real-time iteration as one Function (:mod:`controllers.nmpc.step`): what the
        generated C runs, and with ``qp_max_iter`` what :meth:`step` runs."""
        cruise = self._cruise_multipliers() if self.condensed else None
        return rti_step_function(self.prepare, self.form, self.qp, self.qp_cold, self.plan,
                                 self.car.params.vehicle.max_friction_torque,
                                 self.tuning.kkt_tolerance, cruise)  # fmt: skip

    def _cruise_multipliers(self) -> tuple[np.ndarray, np.ndarray]:
        """The multipliers of the QP at a steady straight cruise (:data:`CRUISE`: no demand,
        no steer), solved from none: the working set a cold sample of the condensed QP starts
        from. Measured on energy_rti_condensed's trace, the first sample (a cruise at 100 km/h,
        mu 0.3) took DAQP 30 iterations from none, 3.2 M instructions against 2.0 M warm."""
        speed, mu = CRUISE
        nu = self.plan.nu
        args = [np.r_[speed, np.zeros(4)], 0.0, 0.0, 0.0, 0.0, CRUISE_CHARGE_LIMIT, mu,
                np.zeros(nu), np.zeros(self.plan.size), 0.0]  # fmt: skip
        _, x, lbx, ubx, par, _ = (np.asarray(v).ravel() for v in self.prepare(*args))
        # evaluated once by CasADi's virtual machine (the same numbers, measured bit for bit):
        # ``form.at`` would compile the condensed data for this one call
        qp = self.form.of(x, par, lbx, ubx)
        out = self.qp(h=qp.H, g=qp.g, a=qp.A, lba=qp.lba, uba=qp.uba, lbx=qp.lbd, ubx=qp.ubd)
        return np.asarray(out["lam_x"]).ravel(), np.asarray(out["lam_a"]).ravel()

    @functools.cached_property
    def compiled_step(self) -> ca.Function:
        """:attr:`rti_step` as the C package compiles it (the fixes of :mod:`models.generated_c`:
        DAQP warm started from the previous multipliers, its iteration limit, a judged flag), so
        that the Python controller runs the package's code; compiled once, cached by source."""
        return compiled_step(self.rti_step, *self._c_fixes(), optimisation=CONDENSED_OPTIMISATION)

    def _c_fixes(self) -> tuple[tuple[str, ...], dict[str, int], tuple[str, ...]]:
        """What the step's C needs beside CasADi's generation: the QP solvers whose flag the
        step judges, a DAQP solver's iteration limit, the casadi wheel's libraries it links."""
        tu = self.tuning
        qps = [self.form.solver_names(f.name()) for f in (self.qp, self.qp_cold) if f is not None]
        judged = tuple(name for names in qps for name in names)
        limits = {qps[0][-1]: tu.qp_max_iter} if self.condensed and tu.qp_max_iter else {}
        return judged, limits, LIBRARIES.get(tu.qp_solver, ())

    def reset(self, context: ControlContext) -> None:
        """Forget the previous plan and its multipliers (the next step starts cold)."""
        self.last_call: tuple[list, list] | None = None
        self.x_prev: np.ndarray | None = None
        self.lam_x: np.ndarray | None = None
        self.lam_g: np.ndarray | None = None
        self.u_prev = np.zeros(Input.size())
        self.failures = 0
        self.diverged = False  # the last RTI found the plan outside the model's domain

    def _wheel_speeds(self, z: np.ndarray, reference: Reference) -> np.ndarray:
        """The wheel speeds the car knows [rad/s]; where none are given, each wheel free
        rolling at its centre's speed."""
        if reference.wheel_speeds is not None:
            return np.asarray(reference.wheel_speeds, dtype=float)
        return np.asarray(self._free_rolling(z, reference.delta)).ravel()

    @functools.cached_property
    def _free_rolling(self) -> ca.Function:
        z, delta = ca.SX.sym("z", 5), ca.SX.sym("delta")
        speeds = self.car.vehicle.wheel_centre_speeds(z, delta) / self.car.params.vehicle.R
        return ca.Function("free_rolling", [z, delta], [speeds])

    def _one_function(self, args: list, initialised: bool) -> tuple[StepResult, int]:
        """One real-time iteration through :attr:`rti_step` (the generated C's code; the
        condensed QP's: :attr:`compiled_step`, the C itself), its QP within the ``qp_max_iter``
        budget. Its iterations: those of the QP solver the step ran (the budgeted one when warm,
        else the cold start's), read from that solver's statistics (none from the compiled
        step, nor from DAQP)."""
        if self.condensed:
            out, iterations = self.compiled_step(*args), 0
        else:
            out = self.rti_step(*args)
            ran = self.qp if initialised or self.qp_cold is None else self.qp_cold
            iterations = int(ran.stats().get("iter_count", 0))
        result = StepResult(*(np.asarray(v).ravel() for v in out))
        self.last_call = (args, list(result))
        return result, iterations

    def _solved(
        self, args: list, memory: list, initialised: bool
    ) -> tuple[StepResult, int, dict[str, float]]:
        """One sample by ipopt or the Python SQP, its result as the one-Function step's
        (:func:`controllers.nmpc.step.fallback_rule` on a failure), its iterations and the
        route's own statistics."""
        x0, x0_rti, lbx, ubx, par, limits = (np.asarray(v).ravel() for v in self.prepare(*args))
        self.last_parameters, self.last_bounds = par, (lbx, ubx)
        self.last_call = None
        plan, info = self.plan, {}
        if self.tuning.solver == "ipopt":
            x, lam_x, lam_g, ok, iterations = self._ipopt(x0, par, lbx, ubx)
            residual = 0.0
        else:
            x, lam_x, lam_g, ok, sqp_steps, iterations = self._rti(x0_rti, par, lbx, ubx)
            residual = self.residual
            info = {"preparation_us": self.phase_ns[0] / 1e3,
                    "feedback_us": self.phase_ns[1] / 1e3,
                    "sqp_steps": float(sqp_steps)}  # fmt: skip
        if ok:
            u, kept, slack = x[plan.u(0)] * KN, 1.0, x[plan.slack(0)]
        else:
            apply, kept = fallback_rule(initialised, not self.diverged, self.condensed)
            u = x0[plan.u(0)] * KN if apply else self.u_prev
            x, lam_x, lam_g, slack = x0, memory[1], memory[2], np.zeros(plan.ns)
        upper = np.r_[np.full(4, self.car.params.vehicle.max_friction_torque), limits[0]]
        result = StepResult(np.clip(u, 0.0, upper), x, lam_x, lam_g,
                            np.array([float(kept)]), slack, np.array([0.0 if ok else 1.0]),
                            np.array([residual]))  # fmt: skip
        if ok and self.tuning.solver == "rti" and self.tuning.rti_iterations == 1:
            self.last_call = (args + memory[1:], list(result))
        return result, iterations, info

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
            qp = self.form.at(x, par, lbx, ubx)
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
            if self.form.project is not None:
                x = np.asarray(self.form.project(x, par)).ravel()
            lam_x, lam_g = np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_a"]).ravel()
            if np.max(np.abs(d)) < self.tuning.step_tolerance:
                break
        return x, lam_x, lam_g, bool(np.all(np.isfinite(x))), iteration, qp_iterations

    def _memory(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The plan and multipliers of a cold start (zeros of their sizes)."""
        n_lam_x, n_lam_g = self.plan.size, self.lbg.size
        if self.tuning.solver == "rti":  # the QP's multipliers (the condensed QP's are fewer)
            n_lam_x, n_lam_g = (self.qp.sparsity_in(k).numel() for k in ("lam_x0", "lam_a0"))
        return np.zeros(self.plan.size), np.zeros(n_lam_x), np.zeros(n_lam_g)

    def deployment(self) -> Deployment:
        """The real-time iteration for code generation: ``nmpc_rti_step`` = prepare, the
        Gauss-Newton QP data, one QP solve (``qp_solver``), its KKT test, the torques (needs
        ``solver: rti``)."""
        if self.tuning.solver != "rti" or self.tuning.rti_iterations != 1:
            raise ValueError("code generation is for the real-time iteration: solver rti, "
                             "rti_iterations 1")  # fmt: skip
        step = self.rti_step
        N, n_w = self.plan.horizon, self.plan.size
        state = "z and the previous torques" if self.plan.lifted else "z"
        layout = f"{n_w} (x_0, then per interval u, kappa, slacks, x_next; x: {state}; scaled)"
        inputs = ports(
            "z",
            "delta",
            "decel",
            "r_des",
            "beta_des",
            "charge_limit",
            "mu",
            torque_port("u_prev", "previous command (input-rate term)"),
            Port("x_prev", "-", f"previous plan, {layout}"),
            Port("initialised", "-", "0 before the first solve (cold start), else 1"),
            Port("lam_x_prev", "-", "previous bound multipliers"),
            Port("lam_g_prev", "-", "previous constraint multipliers"),
        )
        outputs = (
            torque_port("torques", "command, within the bounds"),
            Port("x", "-", f"the plan after one SQP step, {layout}"),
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
        form = ", condensed onto the motor torque, slips and slacks" if self.condensed else ""
        summary = (
            f"NMPC real-time iteration, horizon {N} x {tu.dt:g} s: one Gauss-Newton SQP "
            f"step on the shifted plan, its QP{form} by {solver[tu.qp_solver]}{budget}"
        )
        judged, limits, libraries = self._c_fixes()
        return Deployment("nmpc", step, inputs, outputs, summary, 1e-6, memory, libraries,
                          judged, limits, float_tolerance=FLOAT_TOLERANCE,
                          float_unchecked=FLOAT_UNCHECKED)  # fmt: skip

    def step(self, t: float, z: np.ndarray, reference: Reference) -> Command:
        """Solve the horizon's OCP (ipopt, or one RTI step) warm started from the shifted plan;
        its first torques."""
        start = time.perf_counter_ns()
        initialised = self.x_prev is not None
        memory = [self.x_prev, self.lam_x, self.lam_g] if initialised else list(self._memory())
        ref = reference
        args = [z, ref.delta, ref.decel_cmd, ref.r_des, ref.beta_des, ref.charge_power_limit,
                ref.mu, self.u_prev, memory[0], float(initialised)]  # fmt: skip
        if self.plan.wheels:
            args.insert(1, self._wheel_speeds(z, reference))
        if self.runs_c or (self.tuning.solver == "rti" and self.tuning.qp_max_iter is not None):
            result, iterations = self._one_function(args + memory[1:], initialised)
            info = {"fallback": float(result.fallback[0]),
                    "kkt_residual": float(result.kkt_residual[0])}  # fmt: skip
        else:
            result, iterations, info = self._solved(args, memory, initialised)
        status = "ok"
        if result.fallback[0] > 0.5:
            self.failures += 1
            status = "fallback"
        self.x_prev = result.x if result.initialised_next[0] > 0.5 else None
        self.lam_x, self.lam_g = result.lam_x, result.lam_g
        self.u_prev = result.torques
        info = {"failures": float(self.failures), "slack_yaw": float(result.slack[0]),
                "slack_sideslip": float(result.slack[1])} | info  # fmt: skip
        if self.plan.wheels:
            info["slack_slip"] = float(result.slack[2])
        return Command(result.torques, time.perf_counter_ns() - start, iterations, status, info)
