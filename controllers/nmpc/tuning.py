"""The NMPC's tuning: horizon, weights, envelopes and the solver, and the option combinations
the configured step would ignore, refused."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, PositiveInt, model_validator

from controllers.base import Tuning

# the options only the real-time iteration reads, and those only ipopt reads
RTI_OPTIONS = ("qp_solver", "move_blocks", "slack_blocks", "block_hold", "slip_step_limit",
               "rti_iterations", "rti_regularization", "step_tolerance", "qp_max_iter",
               "kkt_tolerance")  # fmt: skip
IPOPT_OPTIONS = ("max_iter", "tolerance")


class NMPCTuning(Tuning):
    """Horizon, weights, envelopes and the solver of the NMPC."""

    horizon: int = Field(default=20, ge=2, le=100, description="shooting intervals N [-]")
    dt: float = Field(default=0.05, gt=0.0, le=0.5, description="interval length [s]")
    prediction: Literal["quasi_static", "wheels"] = Field(
        default="quasi_static",
        description="the prediction's wheels: quasi_static (each wheel's slip solves its "
        "torque balance, a decision bounded by the peak slip; the reduced model of Appendix 1) "
        "or wheels (the wheel speeds are states with their rotational dynamics, eqs 5-8, the "
        "slips the states', their envelope soft: the prediction sees a wheel lock) [-]",
    )
    wheel_substeps: int = Field(
        default=5,
        ge=1,
        le=50,
        description="semi-implicit Euler steps per interval of the wheels' prediction "
        "(models.integration.semi_implicit_step; docs/nmpc.md: its error against the plant) [-]",
    )
    w_slip: float = Field(
        default=1e4,
        gt=0.0,
        description="exact penalty per unit of the wheels' slip-envelope slack (prediction "
        "wheels): a slip beyond the peak by 0.01 costs as a 0.1 rad/s yaw-rate slack [-]",
    )
    solver: Literal["ipopt", "rti"] = Field(
        default="ipopt",
        description="ipopt to convergence, or the real-time iteration (Gauss-Newton SQP "
        "steps on one QP each) [-]",
    )
    qp_solver: Literal["qrqp", "hpipm", "daqp"] = Field(
        default="qrqp",
        description="the RTI's QP solver: qrqp (CasADi's active set on the whole QP), hpipm "
        "(a Riccati interior point on the stage structure; the previous torques become states) "
        "or daqp (a dual active set on the QP condensed onto the motor torque, slips and "
        "slacks, controllers.nmpc.qp_condensed) [-]",
    )
    move_blocks: tuple[PositiveInt, ...] | None = Field(
        default=None,
        description="move blocking of the RTI's condensed QP (qp_solver daqp; ipopt ignores "
        "it): the intervals of each block over which the motor torque and the slips are held "
        "(the friction torques follow the state), from the start of "
        "the horizon, the last block lengthened or cut to end at the horizon, e.g. "
        "[1, 1, 1, 1, 1, 1, 6, 8]; none: every interval free [-]",
    )
    slack_blocks: tuple[PositiveInt, ...] | None = Field(
        default=None,
        description="the condensed QP's soft-envelope slacks held likewise, e.g. [20]: one "
        "yaw-rate and one side-slip slack for the whole horizon; none: as move_blocks [-]",
    )
    block_hold: Literal["absolute", "relative"] = Field(
        default="absolute",
        description="what a block holds over its intervals (qp_solver daqp, with blocks): "
        "absolute (every interval takes its block's first interval's plan plus the block's "
        "step: the plan is held piecewise constant) or relative (every interval takes its own "
        "plan plus the block's step: the step is held, the plan keeps its shape, so a plan "
        "shifted from sample to sample is refined at every interval over time) [-]",
    )
    slip_step_limit: float | None = Field(
        default=None,
        gt=0.0,
        le=1.0,
        description="the condensed QP's trust region (qp_solver daqp): the largest step of "
        "each planned slip per sample; at the peak the QP's linearised tyre is flat in the slip "
        "and the step is otherwise free to jump across the slip range; none: no limit [-]",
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
    def _wheels_by_ipopt(self) -> NMPCTuning:
        """The wheel prediction converged by ipopt only (measured, docs/nmpc.md: one
        Gauss-Newton step per sample on it drives the wheels past their peak)."""
        if self.prediction == "wheels" and self.solver != "ipopt":
            raise ValueError(
                f"prediction 'wheels' with solver {self.solver!r}: the real-time iteration's "
                "one Gauss-Newton step per sample does not converge on the wheels' dynamics "
                "(measured on straight-line braking on mu 0.3: the wheels lock; docs/nmpc.md, "
                "'Why the real-time iteration refuses it'); use solver 'ipopt', or prediction "
                "'quasi_static'"
            )
        return self

    @model_validator(mode="after")
    def _no_option_the_step_ignores(self) -> NMPCTuning:
        """Refuse a value, other than its default, of an option the configured step never
        reads (a study that sets it would believe it had an effect)."""
        ignored: dict[str, str] = {}
        if self.prediction == "quasi_static":
            ignored |= dict.fromkeys(("wheel_substeps", "w_slip"), "the quasi-static "
                                     "prediction has no wheel speeds (set prediction to "
                                     "'wheels')")  # fmt: skip
        if self.solver == "ipopt":
            ignored |= dict.fromkeys(RTI_OPTIONS, "solver 'ipopt' reads none of the real-time "
                                     "iteration's options (set solver to 'rti')")  # fmt: skip
        else:
            ignored |= dict.fromkeys(IPOPT_OPTIONS, "solver 'rti' reads none of ipopt's "
                                     "options (set solver to 'ipopt')")  # fmt: skip
            if self.qp_solver != "daqp":
                ignored |= dict.fromkeys(("move_blocks", "slack_blocks", "block_hold",
                                          "slip_step_limit"),
                                         "it shapes the condensed QP, which qp_solver 'daqp' "
                                         f"solves; qp_solver '{self.qp_solver}' solves the whole "
                                         "QP (set qp_solver to 'daqp')")  # fmt: skip
            if self.qp_max_iter is not None:
                ignored["rti_iterations"] = ("a QP iteration budget runs one real-time "
                                             "iteration per sample (controllers/nmpc/step.py; "
                                             "set qp_max_iter to null)")  # fmt: skip
            if self.rti_iterations == 1:
                ignored["step_tolerance"] = ("it ends the SQP steps of a sample early, and "
                                             "rti_iterations 1 takes one")  # fmt: skip
        for name, why in ignored.items():
            value = getattr(self, name)
            if value != type(self).model_fields[name].default:
                shown = list(value) if isinstance(value, tuple) else value
                raise ValueError(f"{name} {shown!r} would be ignored: {why}; or leave "
                                 f"{name} out")  # fmt: skip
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
