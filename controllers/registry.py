"""The controllers the workbench knows, by the name studies use, with their tuning schemas."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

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
    # named tunings (``workbench codegen --tuning NAME``); "default" is the schema's defaults
    presets: dict[str, dict] = field(default_factory=dict)

    def preset(self, name: str) -> Tuning:
        """The named tuning, validated; KeyError names the ones there are."""
        if name == "default":
            return self.tuning()
        if name not in self.presets:
            known = ", ".join(["default", *self.presets])
            raise KeyError(f"controller {self.name!r} has no tuning {name!r}; known: {known}")
        return self.tuning.model_validate(self.presets[name])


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
            # the paper's two weightings as in studies/paper.yaml (units: docs/modelling.md)
            {
                "Q1": {"Q": [1.0, 0.0, 0.0, 0.0, 0.0], "R": [1.0, 1.0, 1.0, 1.0, 0.05]},
                "Q2": {"Q": [1.0, 0.01, 0.01, 0.001, 0.0], "R": [1.0, 1.0, 1.0, 1.0, 0.05]},
            },
        ),
        ControllerSpec(
            "two_stage",
            TwoStageTuning,
            TwoStage,
            "LQR yaw moment on the linear bicycle, then QP allocation (osqp / clarabel / qrqp)",
            # as studies/compare.yaml (energy_osqp, stability_osqp)
            {
                "energy": {"Q_beta": 0.1, "Q_r": 1.0, "w_M": 0.1, "solver": "osqp"},
                "stability": {"Q_beta": 10.0, "Q_r": 100.0, "w_M": 10.0, "solver": "osqp"},
            },
        ),
        ControllerSpec(
            "nmpc",
            NMPCTuning,
            NMPC,
            "nonlinear MPC on the reduced model: ipopt to convergence, or SQP real-time iteration",
            # as studies/compare.yaml
            {
                "energy_rti": {"solver": "rti", "horizon": 20, "w_energy": 1.0, "w_yaw": 10.0},
                "stability_rti": {"solver": "rti", "horizon": 20, "w_energy": 0.1, "w_yaw": 1000.0},
            },
        ),
    )
}
