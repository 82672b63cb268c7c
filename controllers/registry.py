"""The controller families the workbench knows, by the name studies use: everything the
workbench needs of a family is in its :class:`ControllerSpec` (adding a family is one module and
one entry here; see docs/add_a_controller.md)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from controllers.base import Controller, Tuning, TuningRange
from controllers.baselines import FrictionOnly, FrictionOnlyTuning, PhasedRegen, PhasedRegenTuning
from controllers.deployment import Deployable
from controllers.nmpc import NMPC, NMPCTuning
from controllers.sdre import SDRE, SDRETuning
from controllers.two_stage import TwoStage, TwoStageTuning
from models.build import CarModel


@dataclass(frozen=True)
class BenchEntry:
    """One line of ``workbench bench`` for a family: a tuning run on the paper's scenario 2 at
    ``rate_hz``, its Python step timed and, if ``generated``, its C package replayed."""

    name: str
    tuning: dict
    rate_hz: float = 100.0
    generated: bool = True
    note: str = ""


def constant_cost(us: float) -> Callable[[Tuning], float]:
    """A step-cost estimate that does not depend on the tuning."""

    def step_us(tuning: Tuning) -> float:
        """The step's cost [µs], whatever the tuning."""
        return us

    return step_us


@dataclass(frozen=True)
class ControllerSpec:
    """Everything the workbench needs of one controller family.

    Every family's step takes the reduced state z and one friction for the four wheels (with
    ``information: truth`` on a road of patches, the mean of the wheels'; see
    :mod:`workbench.sim.information`). A family whose controller class is
    :class:`~controllers.deployment.Deployable` can be generated to C (``workbench codegen``)."""

    name: str
    tuning: type[Tuning]
    # the controller class (or a factory): takes the car and the family's own tuning type
    build: Callable[[CarModel, Any], Controller]
    summary: str
    # named tunings: ``workbench codegen --tuning NAME``, and ``{preset: NAME, ...}`` in a study
    # file's tunings; "default" is the schema's defaults
    presets: dict[str, dict] = field(default_factory=dict)
    # µs per Python step on this 2-core machine (measured by `workbench bench`), for --dry-run
    step_us: Callable[[Any], float] = field(default=constant_cost(200.0))
    bench: tuple[BenchEntry, ...] = ()
    # what a designer of this family tunes (``workbench tune``): each knob's range and why;
    # empty for a family with nothing to tune (the baselines)
    space: tuple[TuningRange, ...] = ()
    # s to build a controller of a new tuning (compiling what it compiles), for --dry-run
    build_s: Callable[[Any], float] = field(default=constant_cost(0.5))

    def knob(self, path: str) -> TuningRange:
        """The tuning space's knob at ``path``; KeyError names the knobs there are."""
        for knob in self.space:
            if knob.path == path:
                return knob
        known = ", ".join(k.path for k in self.space) or "none (nothing to tune)"
        raise KeyError(f"{path!r} is not in {self.name}'s tuning space; its knobs: {known}")

    @property
    def deployable(self) -> bool:
        """Whether the family's step can be generated to C."""
        return isinstance(self.build, type) and issubclass(self.build, Deployable)

    def preset(self, name: str) -> Tuning:
        """The named tuning, validated; KeyError names the ones there are."""
        if name == "default":
            return self.tuning()
        if name not in self.presets:
            known = ", ".join(["default", *self.presets])
            raise KeyError(f"controller {self.name!r} has no tuning {name!r}; known: {known}")
        return self.tuning.model_validate(self.presets[name])


def _nmpc_step_us(tuning: NMPCTuning) -> float:
    # horizon 20: the RTI on the whole QP ~2 ms (its linearisation compiled; ~4 ms through the
    # one-Function step of a QP budget), on the condensed QP ~1.3 ms (its whole step compiled,
    # move blocks 1-1-1-1-1-1-6-8; measured beside the whole QP's 2.6 ms; 0.7 ms with today's
    # 4-4-4-4-4 in the compare study's runs), ipopt to
    # convergence ~0.12 s; roughly linear in the horizon
    rti = 4000.0 if tuning.qp_max_iter is not None else 2000.0
    if tuning.qp_solver == "daqp":
        rti = 1300.0
    per_step = {"rti": rti, "ipopt": 120000.0}[tuning.solver]
    return per_step * tuning.horizon / 20


def _nmpc_build_s(tuning: NMPCTuning) -> float:
    # the RTI compiles its linearisation (gcc -O1, ~1.5 MB of C at N = 20: ~10 s, measured;
    # the condensed route its whole step, ~7 s) for every new tuning (the weights are
    # constants of the generated code); ipopt builds
    if tuning.solver != "rti":
        return 1.5
    return (7.0 if tuning.qp_solver == "daqp" else 10.0) * tuning.horizon / 20


def _two_stage_build_s(tuning: TwoStageTuning) -> float:
    # the gain schedule's demand compiles for every new tuning, with qrqp the step's QPs too
    # (measured with the other core busy: 3 s; qrqp 9 s)
    return 9.0 if tuning.solver == "qrqp" else 3.0


# Tuning spaces: Q and R, and the NMPC's weights, fix their own scale (a common factor changes
# nothing), so one entry of each stays fixed: the SDRE's Q_u and friction R, the two-stage's
# R_Mz and w_F, the NMPC's w_decel (the driver's deceleration, tracked hard).
SDRE_SPACE = (
    TuningRange("Q.1", (1e-4, 10.0), "log", "lateral speed v [1/(m/s)^2]: Q2's 0.01 from a "
                "hundredth to a thousand times (Q_u = 1 sets the scale)"),
    TuningRange("Q.2", (1e-4, 10.0), "log", "yaw rate r [1/(deg/s)^2]: Q2's 0.01 from a "
                "hundredth to a thousand times; studies/tuning.yaml's sweep 0.001-10 inside"),
    TuningRange("Q.3", (1e-5, 0.1), "log", "roll phi [1/deg^2]: Q2's 0.001 from a hundredth to a "
                "hundred times"),
    TuningRange("R.4", (0.005, 5.0), "log", "motor torque M_rb [1/kN m^2] against the friction "
                "torques' 1: Q2's 0.05 from a tenth to a hundred times (the price of front "
                "regeneration)"),
)  # fmt: skip
TWO_STAGE_SPACE = (
    TuningRange("Q_beta", (0.01, 1e4), "log", "LQR side slip [1/rad^2]: a designer spans "
                "decades (R_Mz = 1 sets the scale)"),
    TuningRange("Q_r", (0.1, 1e5), "log", "LQR yaw rate [1/(rad/s)^2]: energy's 1 to beyond "
                "the sweep's 1000"),
    TuningRange("max_yaw_moment", (0.25, 5.0), "linear", "yaw-moment demand limit [kN m]: one "
                "wheel's friction torque lever on mu 0.3 (~1 kN m) to about what one side's two "
                "wheels make on dry road"),
    TuningRange("w_M", (0.01, 1e4), "log", "allocation yaw-moment error [1/(kN m)^2] against "
                "the braking force's w_F = 1: from the force first to the moment first"),
    TuningRange("utilisation_limit", (0.5, 1.0), "linear", "the allocation's tyre utilisation "
                "limit [-]: the combined force within eta mu Fz, (1 - eta) kept as lateral "
                "headroom (a tyre-workload limit, as control allocation for vehicle stability "
                "uses); 1: the whole friction circle"),
)  # fmt: skip
NMPC_SPACE = (
    TuningRange("w_yaw", (1.0, 1e5), "log", "yaw-rate error [1/(rad/s)^2]: the sweep's 1-1000 "
                "and two decades more (w_decel = 1000 sets the scale)"),
    TuningRange("w_sideslip", (0.01, 1e4), "log", "lateral-speed error [1/(m/s)^2] around the "
                "default 1"),
    TuningRange("w_energy", (0.01, 10.0), "log", "reward per recovered power [1/(10 kW)]: the "
                "price of energy against the tracking terms (w_friction, its friction-side "
                "twin, stays at 0.1)"),
    TuningRange("yaw_error_bound", (0.005, 0.2), "log", "soft envelope on |r - r_des| [rad/s]: "
                "0.3 to 11 deg/s"),
    TuningRange("horizon", (10.0, 30.0), "linear", "shooting intervals [-] of 50 ms (0.5-1.5 s); "
                "the bench runs 20 in ~1 ms of C, 30 costs ~1.5x", integer=True),
)  # fmt: skip

Q2 = {"Q": [1.0, 0.01, 0.01, 0.001, 0.0], "R": [1.0, 1.0, 1.0, 1.0, 0.05]}
STABILITY = {"Q_beta": 10.0, "Q_r": 100.0, "w_M": 10.0, "solver": "osqp"}
ENERGY_RTI = {"solver": "rti", "horizon": 20, "w_energy": 1.0, "w_yaw": 10.0}
STABILITY_RTI = {"solver": "rti", "horizon": 20, "w_energy": 0.1, "w_yaw": 1000.0}
# the RTI's QP condensed onto the motor torque and slips, their steps held over five blocks of
# 4 intervals (each interval keeps its own plan plus its block's step: block_hold relative),
# with two slacks for the horizon and a trust region of 0.01 on each slip's step per sample, by
# DAQP (docs/qp_routes.md; docs/nmpc.md, "The condensed QP on the slips"). Measured against
# the whole QP (docs/nmpc.md, "Holding the step"): within 2 % of its energy or more and 0.1 m of
# its path or closer in 5 of the compare study's 6 NMPC runs (energy_rti in scenario 2: 0.48 m
# more), all 15 of the friction sweep's and 5 of the standard study's 10 (the sine with dwell,
# split mu), no fallback; holding the plan instead (absolute) missed 1, 1 and 7 of them.
# Not yet the named tunings' route for those misses (the sine with dwell 0.5-1.2 m further off)
CONDENSED = {"qp_solver": "daqp", "move_blocks": [4, 4, 4, 4, 4], "slack_blocks": [20],
             "block_hold": "relative", "slip_step_limit": 0.01}  # fmt: skip

CONTROLLERS: dict[str, ControllerSpec] = {
    spec.name: spec
    for spec in (
        ControllerSpec(
            "friction_only",
            FrictionOnlyTuning,
            FrictionOnly,
            "no regeneration; friction split front/rear by static axle load",
            step_us=constant_cost(2.0),
        ),
        ControllerSpec(
            "phased_regen",
            PhasedRegenTuning,
            PhasedRegen,
            "motor first to its limit, then front friction, then rear; no stability logic",
            step_us=constant_cost(15.0),
        ),
        ControllerSpec(
            "sdre",
            SDRETuning,
            SDRE,
            "the paper's SDRE: SDC model, Kleinman ARE, augmented penalties, one-step allocation",
            # the paper's two weightings (units: docs/modelling.md)
            {"Q1": {"Q": [1.0, 0.0, 0.0, 0.0, 0.0], "R": [1.0, 1.0, 1.0, 1.0, 0.05]}, "Q2": Q2},
            step_us=constant_cost(170.0),
            space=SDRE_SPACE,
            # its point, law and step compile for every new tuning or car (weights and car are
            # constants of the generated code): 7.6 s measured with an empty compile cache and
            # nothing else running, 6.8 s per configuration and candidate in the paper fit (2
            # workers; an earlier host: 21 s with the other core busy)
            build_s=constant_cost(7.0),
            bench=(
                BenchEntry("sdre", Q2, note="tuning Q2, Kleinman"),
                BenchEntry(
                    "sdre_scipy_care",
                    Q2 | {"riccati_solver": "scipy"},
                    generated=False,
                    note="tuning Q2, SciPy solve_continuous_are each step",
                ),
                BenchEntry(
                    "sdre_slicot_care",
                    Q2 | {"riccati_solver": "care"},
                    generated=False,
                    note="tuning Q2, python-control's care (SLICOT) each step",
                ),
            ),
        ),
        ControllerSpec(
            "two_stage",
            TwoStageTuning,
            TwoStage,
            "LQR yaw moment on the linear bicycle, then QP allocation (osqp / clarabel / qrqp)",
            {
                "energy": {"Q_beta": 0.1, "Q_r": 1.0, "w_M": 0.1, "solver": "osqp"},
                "stability": STABILITY,
            },
            step_us=constant_cost(250.0),
            space=TWO_STAGE_SPACE,
            build_s=_two_stage_build_s,
            bench=(
                BenchEntry(
                    "two_stage", STABILITY, note="stability; Python OSQP (persistent), C qrqp"
                ),
                BenchEntry(
                    "two_stage_qrqp",
                    STABILITY | {"solver": "qrqp"},
                    generated=False,
                    note="stability; Python qrqp",
                ),
                BenchEntry(
                    "two_stage_daqp",
                    STABILITY | {"solver": "daqp"},
                    note="stability; both QPs by DAQP (the casadi wheel's), Python and C alike",
                ),
                BenchEntry(
                    "two_stage_clarabel",
                    STABILITY | {"solver": "clarabel"},
                    generated=False,
                    note="stability; Python Clarabel (persistent)",
                ),
                BenchEntry(
                    "two_stage_osqp_qpsolvers",
                    STABILITY | {"api": "qpsolvers"},
                    generated=False,
                    note="stability; OSQP through qpsolvers (set up every call)",
                ),
            ),
        ),
        ControllerSpec(
            "nmpc",
            NMPCTuning,
            NMPC,
            "nonlinear MPC on the reduced model: ipopt to convergence, or SQP real-time iteration",
            {
                "energy_rti": ENERGY_RTI,
                "stability_rti": STABILITY_RTI,
                "energy_rti_condensed": ENERGY_RTI | CONDENSED,
                "stability_rti_condensed": STABILITY_RTI | CONDENSED,
            },
            step_us=_nmpc_step_us,
            space=NMPC_SPACE,
            build_s=_nmpc_build_s,
            bench=(
                BenchEntry("nmpc_rti", ENERGY_RTI, note="energy_rti, horizon 20 x 50 ms, qrqp"),
                BenchEntry(
                    "nmpc_rti_daqp",
                    ENERGY_RTI | CONDENSED,
                    note="energy_rti_condensed: as nmpc_rti, the QP condensed onto the motor "
                    "torque and slips (move blocks 4-4-4-4-4, two slacks) by DAQP, warm "
                    "started",
                ),
                BenchEntry(
                    "nmpc_rti_hpipm",
                    ENERGY_RTI | {"qp_solver": "hpipm", "qp_max_iter": 14},
                    note="as nmpc_rti, the QP by HPIPM (Riccati interior point; the casadi "
                    "wheel's generic BLASFEO), at most 14 iterations when warm",
                ),
                BenchEntry(
                    "nmpc_ipopt",
                    ENERGY_RTI | {"solver": "ipopt"},
                    rate_hz=20.0,
                    generated=False,
                    note="as nmpc_rti, ipopt to convergence, 20 Hz",
                ),
            ),
        ),
    )
}
