"""The paper's starting points: friction braking only, and "phased" (category B) regeneration.

Both turn the driver's deceleration demand into a total braking torque
(:func:`controllers.base.braking_force_demand` times R) and split it by fixed rules; neither
looks at yaw rate or side slip.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from controllers.base import ControlContext, Reference, Tuning, braking_force_demand, timed
from models.build import CarModel
from models.layout import Reduced


class FrictionOnlyTuning(Tuning):
    """``front_share``: fraction of the braking torque on the front axle; default (None) is the
    static axle-load share b / (a + b)."""

    front_share: float | None = Field(
        default=None,
        ge=0.0,
        le=1.0,
        description="share of the braking torque on the front axle; none: the static axle-load "
        "share b / (a + b) [-]",
    )


class PhasedRegenTuning(Tuning):
    """``front_capacity_fraction``: the front axle (motor + friction) takes torque up to this
    fraction of its straight-line friction capacity mu Fz_front R before the rear brakes start."""

    front_capacity_fraction: float = Field(
        default=1.0,
        gt=0.0,
        le=1.5,
        description="the front axle takes torque up to this fraction of its straight-line "
        "friction capacity mu Fz_front R before the rear brakes start [-]",
    )


def _split(front: float, rear: float, regen: float) -> np.ndarray:
    """Axle torques split equally left/right, in Input order."""
    return np.array([front / 2, front / 2, rear / 2, rear / 2, regen])


def phased_torques(total: float, motor_limit: float, front_capacity: float) -> np.ndarray:
    """The phased rule [N m]: motor to its limit, then front friction up to the front axle's
    capacity (motor included), then rear friction."""
    regen = min(total, motor_limit)
    front = min(max(front_capacity - regen, 0.0), total - regen)
    return _split(front, total - regen - front, regen)


class FrictionOnly:
    """No regeneration; friction torque split front/rear in a fixed ratio, equal left/right."""

    def __init__(self, car: CarModel, tuning: FrictionOnlyTuning) -> None:
        p = car.params.vehicle
        self.car = car
        self.front_share = tuning.front_share if tuning.front_share is not None else p.b / p.L

    def reset(self, context: ControlContext) -> None:
        """Keep the run's context (the baseline has no memory)."""
        self.context = context

    @timed
    def step(self, t: float, z: np.ndarray, reference: Reference):
        """The demanded braking torque on the friction brakes, split by ``front_share``."""
        total = braking_force_demand(self.car, reference.decel_cmd) * self.car.params.vehicle.R
        return _split(self.front_share * total, (1 - self.front_share) * total, 0.0), 0, "ok", {}


class PhasedRegen:
    """Motor first up to its speed-dependent limit, then front friction up to the front axle's
    capacity, then rear friction; no stability logic (paper section 1, category B)."""

    def __init__(self, car: CarModel, tuning: PhasedRegenTuning) -> None:
        self.car = car
        self.tuning = tuning

    def reset(self, context: ControlContext) -> None:
        """Keep the run's context (the baseline has no memory)."""
        self.context = context

    @timed
    def step(self, t: float, z: np.ndarray, reference: Reference):
        """Motor first, then the front friction brakes up to the front axle's capacity, then the
        rear."""
        R = self.car.params.vehicle.R
        front_load = float(self.car.vehicle.Fz_static[:2].sum())
        # the front axle's capacity at the friction the car believes now
        front_capacity = self.tuning.front_capacity_fraction * reference.mu * front_load * R
        total = braking_force_demand(self.car, reference.decel_cmd) * R
        limit = float(self.car.powertrain.regen_limit(z[Reduced.u_f] / R))
        return phased_torques(total, limit, front_capacity), 0, "ok", {}
