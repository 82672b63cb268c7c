"""The controllers the workbench knows, by the name studies use, with their tuning schemas."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from controllers.base import Controller, Tuning
from controllers.baselines import FrictionOnly, FrictionOnlyTuning, PhasedRegen, PhasedRegenTuning
from controllers.nmpc import NMPC, NMPCTuning
from controllers.sdre import SDRE, SDRETuning
from controllers.two_stage import TwoStage, TwoStageTuning
from models.build import CarModel


@dataclass(frozen=True)
class ControllerSpec:
    """How to build one controller family from (model, tuning)."""

    name: str
    tuning: type[Tuning]
    build: Callable[[CarModel, Tuning], Controller]
    summary: str


CONTROLLERS: dict[str, ControllerSpec] = {
    spec.name: spec
    for spec in (
        ControllerSpec(
            "friction_only",
            FrictionOnlyTuning,
            FrictionOnly,
            "no regeneration; friction split front/rear by static axle load",
        ),
        ControllerSpec(
            "phased_regen",
            PhasedRegenTuning,
            PhasedRegen,
            "motor first to its limit, then front friction, then rear; no stability logic",
        ),
        ControllerSpec(
            "sdre",
            SDRETuning,
            SDRE,
            "the paper's SDRE: SDC model, Kleinman ARE, augmented penalties, one-step allocation",
        ),
        ControllerSpec(
            "two_stage",
            TwoStageTuning,
            TwoStage,
            "LQR yaw moment on the linear bicycle, then QP allocation (osqp / clarabel)",
        ),
        ControllerSpec(
            "nmpc",
            NMPCTuning,
            NMPC,
            "nonlinear MPC on the reduced model: ipopt to convergence, or SQP real-time iteration",
        ),
    )
}
