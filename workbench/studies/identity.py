"""A run's identity: what of its resolved configuration its content address hashes.

The policy is versioned so that a stored run keeps its id whatever is added later. Policy 1
(:data:`POLICY`, the ids every stored run and reference table has) hashes each family's tuning
fields and the simulation settings that existed when it was frozen (:data:`FROZEN_TUNING`,
:data:`FROZEN_SIMULATION`) as they are, and any field added since only where its value differs
from its default. A new field therefore needs no entry anywhere: at its default (the behaviour
from before it) the ids stay; set, it is in them. A family registered after the freeze has no
frozen fields, so the same rule covers all of its fields.

What this policy cannot see is a field's default changing what a run computes: such a change
must make a new policy (and regenerate the reference tables in a commit that says so);
``tests/test_run_identity.py`` holds the stored ids to this one.
"""

from __future__ import annotations

from typing import Any

from controllers.registry import CONTROLLERS
from workbench.sim.simulator import SimulationSettings

POLICY = 1
# each family's tuning fields at the freeze (commit 7efd1ef): hashed at every value
FROZEN_TUNING: dict[str, frozenset[str]] = {
    "friction_only": frozenset({"front_share"}),
    "phased_regen": frozenset({"front_capacity_fraction"}),
    "sdre": frozenset({
        "Q", "R", "torque_unit", "kleinman_iterations", "slip_newton_steps", "riccati_solver",
        "angle_unit", "roll_reference", "sideslip_reference", "motor_penalty", "tyre_penalty",
        "yaw_error_bound", "yaw_penalty", "sideslip_bound_deg", "sideslip_penalty",
    }),
    "two_stage": frozenset({
        "Q_beta", "Q_r", "R_Mz", "speed_grid", "max_yaw_moment", "w_F", "w_M",
        "utilisation_limit", "solver", "api",
    }),
    "nmpc": frozenset({
        "horizon", "dt", "solver", "qp_solver", "max_iter", "tolerance", "rti_iterations",
        "rti_regularization", "step_tolerance", "qp_max_iter", "kkt_tolerance", "w_decel",
        "w_yaw", "w_sideslip", "w_energy", "w_friction", "w_rate", "yaw_error_bound",
        "sideslip_bound", "w_slack",
    }),
}  # fmt: skip
# the simulation settings at the freeze: hashed at every value
FROZEN_SIMULATION = frozenset({
    "controller_rate_hz", "plant_step_s", "actuator_tau_s", "max_sideslip_deg",
    "max_heading_error_deg", "stop_speed",
})  # fmt: skip


def _identity(values: dict[str, Any], defaults: dict[str, Any], frozen: frozenset[str]) -> dict:
    return {k: v for k, v in values.items() if k in frozen or v != defaults.get(k)}


def tuning_identity(family: str, tuning: dict[str, Any]) -> dict[str, Any]:
    """A resolved tuning as the run's identity takes it (policy 1)."""
    defaults = CONTROLLERS[family].tuning().model_dump(mode="json")
    return _identity(tuning, defaults, FROZEN_TUNING.get(family, frozenset()))


def simulation_identity(settings: SimulationSettings) -> dict[str, Any]:
    """The simulation settings as the run's identity takes them (policy 1)."""
    defaults = SimulationSettings().model_dump(mode="json")
    return _identity(settings.model_dump(mode="json"), defaults, FROZEN_SIMULATION)
