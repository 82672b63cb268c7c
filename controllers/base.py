"""The controller interface: what every braking controller receives and returns.

A controller is a plain object built from (model, tuning). The simulator calls ``reset`` once per
run and ``step`` at every sample; it knows nothing of how a controller works inside. At every
sample a controller gets what the car knows then: the reduced state z = [u_f, v, r, phi, dphi]
(true, or the Vehicle State Estimator's estimate) and the supervisor's :class:`Reference` with
the friction the car believes (true, estimated or assumed); never the simulator's internals.
Units SI; torques are magnitudes >= 0 in :class:`models.layout.Input` order.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict

from models.build import CarModel
from models.smooth import Expr


class Tuning(BaseModel):
    """Base of every controller's tuning: frozen, unknown keys rejected, every number finite."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


@dataclass(frozen=True)
class ControlContext:
    """What a controller may know about the run before it starts."""

    sample_time: float  # controller period [s]


@dataclass(frozen=True)
class Reference:
    """What the supervisor hands the controller at one sample: the driver's demand, the
    reference model's targets and the friction, all as the car knows them."""

    t: float  # time [s]
    delta: float  # front wheel steer angle [rad]
    decel_cmd: float  # demanded deceleration [m/s^2], >= 0
    r_des: float  # desired yaw rate [rad/s]
    beta_des: float = 0.0  # desired side slip [rad]: the reference model's steady side slip
    charge_power_limit: float = float("inf")  # battery's charge-power limit now [W] (supervisor)
    # road friction the car believes now [-]: one value for the four wheels (the SDC form, the
    # allocation rows and the NMPC's stage model take one mu)
    mu: float = field(kw_only=True)
    # whether the brake ECU's ABS acts on each wheel (Wheel order), as it reports on the bus one
    # sample late; all False where the brake system's layer does not run (docs/brakes.md)
    abs_active: tuple[bool, bool, bool, bool] = field(
        default=(False, False, False, False), kw_only=True
    )
    # the wheel speeds the car knows [rad/s] (Wheel order): measured by the wheel-speed sensors,
    # or the truth where the state is; None where no one gave them (a controller that needs them
    # then assumes free rolling)
    wheel_speeds: tuple[float, float, float, float] | None = field(default=None, kw_only=True)


@dataclass(frozen=True)
class Command:
    """Torques [N m] in Input order plus the solve statistics of the step that made them."""

    torques: np.ndarray
    wall_time_ns: int = 0
    iterations: int = 0
    status: str = "ok"  # "ok", or a short word for what happened (e.g. "fallback", "clipped")
    stats: dict[str, float] = field(default_factory=dict)


class Controller(Protocol):
    """Every controller implements this."""

    def reset(self, context: ControlContext) -> None:
        """Prepare for a new run (clear warm starts, memories)."""

    def step(self, t: float, z: np.ndarray, reference: Reference) -> Command:
        """Torques for the next sample period from the reduced state ``z``."""


def braking_force_demand(car: CarModel, decel: Expr) -> Expr:
    """Total longitudinal tyre force [N] that decelerates the car at ``decel`` [m/s^2].

    With the wheels decelerating along (quasi-static), the brakes also slow the wheels' inertia:
    the torque at the wheels is (m + 4 I_w / R^2) decel R.
    """
    p = car.params.vehicle
    return (p.m + 4.0 * p.I_w / p.R**2) * decel


def timed(step_body):
    """Wrap a step body ``(self, t, z, ref) -> (torques, iterations, status, stats)`` so the
    returned :class:`Command` carries its wall time from ``perf_counter_ns``."""

    def step(self, t: float, z: np.ndarray, reference: Reference) -> Command:
        start = time.perf_counter_ns()
        torques, iterations, status, stats = step_body(self, t, z, reference)
        elapsed = time.perf_counter_ns() - start
        return Command(np.asarray(torques, dtype=float), elapsed, iterations, status, stats)

    step.__doc__ = step_body.__doc__
    return step


@dataclass(frozen=True)
class TuningRange:
    """One knob of a family's tuning space: a field (``Q_r``, or an element ``Q.2``), the range
    a competent designer of that family would search, how to search it and why that range.

    ``to_unit`` / ``from_unit`` map the range onto [0, 1] (the search's box): linearly, or in
    the logarithm for a knob that matters by its order of magnitude; an ``integer`` knob (a
    horizon) is rounded to the nearest whole number."""

    path: str
    bounds: tuple[float, float]
    scale: str = "linear"  # "linear" or "log"
    why: str = ""
    integer: bool = False

    def __post_init__(self) -> None:
        lo, hi = self.bounds
        if not lo < hi:
            raise ValueError(f"{self.path}: bounds [{lo}, {hi}]: the lower must be below the upper")
        if self.scale not in ("linear", "log"):
            raise ValueError(f"{self.path}: scale {self.scale!r}: 'linear' or 'log'")
        if self.scale == "log" and lo <= 0.0:
            raise ValueError(f"{self.path}: bounds [{lo}, {hi}]: a log scale needs a lower > 0")

    def to_unit(self, value: float) -> float:
        """``value`` in the search's box: 0 at the lower bound, 1 at the upper."""
        return unit_of(value, self.bounds, self.scale)

    def from_unit(self, unit: float) -> float:
        """The value at ``unit`` (clipped into the bounds; rounded for an integer knob)."""
        value = value_at(unit, self.bounds, self.scale)
        return float(round(value)) if self.integer else value


def unit_of(value: float, bounds: tuple[float, float], scale: str) -> float:
    """``value`` mapped onto [0, 1] over ``bounds``, linearly or in its logarithm."""
    lo, hi = bounds
    if scale == "log":
        return math.log(value / lo) / math.log(hi / lo)
    return (value - lo) / (hi - lo)


def value_at(unit: float, bounds: tuple[float, float], scale: str) -> float:
    """The value at ``unit`` of [0, 1] over ``bounds`` (clipped into them)."""
    lo, hi = bounds
    unit = min(max(unit, 0.0), 1.0)
    if scale == "log":
        return lo * (hi / lo) ** unit
    return lo + unit * (hi - lo)
