"""Scenarios: initial speed, friction, the driver's steering and braking profiles, duration.

The paper's manoeuvre (section 4, docs/modelling.md): at 100 km/h on mu = 0.3, from t = 3 s a 1 s
ramp to a front wheel angle delta_0 that gives a steady lateral acceleration of 0.6 mu g, held; from
t = 14 s a 0.5 s ramp to the demanded deceleration, held; the run ends at 20 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    Field,
    Tag,
    TypeAdapter,
    ValidationError,
    model_validator,
)

from models.build import CarModel
from models.steady_state import SteadyStateSolver
from workbench.config import Strict, by_kind
from workbench.sim.driver import PathFollower, PreviewDriver
from workbench.sim.manoeuvres import DERIVED, Manoeuvre
from workbench.sim.standards import G_STANDARD


class _SteadyAngle(Strict):
    """delta_0 [rad, > 0 left] given directly, as the steady lateral acceleration it produces,
    ``lateral_accel_fraction`` of mu g at the initial speed, or as the steady circle of
    ``radius_m`` at the initial speed (> 0 left; both solved on the 8-DOF model)."""

    delta_0: float | None = Field(default=None, ge=-0.3, le=0.3)
    lateral_accel_fraction: float | None = Field(default=None, gt=-0.95, lt=0.95)
    radius_m: float | None = None

    @model_validator(mode="after")
    def _one_of(self) -> _SteadyAngle:
        given = [self.delta_0, self.lateral_accel_fraction, self.radius_m]
        if sum(v is not None for v in given) != 1:
            raise ValueError("give exactly one of delta_0, lateral_accel_fraction and radius_m")
        if self.radius_m is not None and abs(self.radius_m) < 5.0:
            raise ValueError("radius_m must be at least 5 m in magnitude")
        return self


class SteeringProfile(_SteadyAngle):
    """Ramp from 0 at ``t_start`` over ``ramp_s`` to the front wheel angle delta_0, then hold
    (``kind: ramp_hold``, the default)."""

    t_start: float = Field(default=3.0, ge=0.0)
    ramp_s: float = Field(default=1.0, gt=0.0, le=60.0)

    def angle(self, t: float, amplitude: float) -> float:
        """Front wheel steer angle [rad] at time t [s] for the resolved delta_0 ``amplitude``."""
        return amplitude * _ramp(t, self.t_start, self.ramp_s)


class SteadyHold(_SteadyAngle):
    """delta_0 held from t = 0 (``kind: hold``): with the scenario's ``start: steady`` the car
    starts in the steady turn of that angle."""

    kind: Literal["hold"]

    def angle(self, t: float, amplitude: float) -> float:
        """Front wheel steer angle [rad]: ``amplitude`` at every time."""
        return amplitude


class SineWithDwell(Strict):
    """The sine-with-dwell steer of FMVSS 126 (49 CFR 571.126, its sine-with-dwell test): a sine of
    ``frequency_hz`` (0.7 Hz) from ``t_start``, held for ``dwell_s`` (0.5 s) at its second peak,
    then completed to zero. Amplitude [rad of front wheel angle, > 0 first to the left or
    ``direction: right``]: given, or ``amplitude_A`` times A, the steer that gives a steady
    lateral acceleration of ``A_lateral_accel`` (default 0.3 g, the standard's slowly
    increasing steer) or ``A_lateral_accel_fraction`` of mu g (for low friction, where 0.3 g is
    not reachable) at the initial speed. The standard states A as a hand-wheel angle; with a
    fixed steering ratio the multiples are the same."""

    kind: Literal["sine_with_dwell"]
    t_start: float = Field(default=1.0, ge=0.0)
    frequency_hz: float = Field(default=0.7, gt=0.0, le=5.0)
    dwell_s: float = Field(default=0.5, ge=0.0, le=5.0)
    direction: Literal["left", "right"] = "left"
    amplitude_rad: float | None = Field(default=None, gt=0.0, le=0.3)
    amplitude_A: float | None = Field(default=None, gt=0.0, le=20.0)
    A_lateral_accel: float | None = Field(default=None, gt=0.0, le=15.0)
    A_lateral_accel_fraction: float | None = Field(default=None, gt=0.0, lt=0.95)

    @model_validator(mode="after")
    def _amplitude(self) -> SineWithDwell:
        if (self.amplitude_rad is None) == (self.amplitude_A is None):
            raise ValueError("give exactly one of amplitude_rad and amplitude_A")
        if self.A_lateral_accel is not None and self.A_lateral_accel_fraction is not None:
            raise ValueError("give at most one of A_lateral_accel and A_lateral_accel_fraction")
        return self

    @property
    def completion(self) -> float:
        """Completion of steer [s]: the end of the last quarter sine."""
        return self.t_start + 1.0 / self.frequency_hz + self.dwell_s

    def angle(self, t: float, amplitude: float) -> float:
        """Front wheel steer angle [rad] at time t [s] for the resolved ``amplitude``."""
        tau, period = t - self.t_start, 1.0 / self.frequency_hz
        sign = 1.0 if self.direction == "left" else -1.0
        if tau <= 0.0 or tau >= period + self.dwell_s:
            return 0.0
        if tau < 0.75 * period:
            return sign * amplitude * math.sin(2.0 * math.pi * self.frequency_hz * tau)
        if tau < 0.75 * period + self.dwell_s:
            return -sign * amplitude
        return sign * amplitude * math.sin(2.0 * math.pi * self.frequency_hz * (tau - self.dwell_s))


Steering = Annotated[
    Annotated[SteeringProfile, Tag("ramp_hold")]
    | Annotated[SteadyHold, Tag("hold")]
    | Annotated[SineWithDwell, Tag("sine_with_dwell")],
    by_kind("ramp_hold"),
]


class BrakingProfile(Strict):
    """Ramp from 0 at ``t_start`` over ``ramp_s`` to the deceleration ``decel`` [m/s^2], hold."""

    t_start: float = Field(default=14.0, ge=0.0)
    ramp_s: float = Field(default=0.5, gt=0.0, le=60.0)
    decel: float = Field(ge=0.0, le=10.0)


MAX_PATCHES = 8
FAR = 1e30  # an unbounded side of a patch
PATCH_FIELDS = ("x_min", "x_max", "y_min", "y_max", "s_min", "s_max", "mu")


class Patch(Strict):
    """A rectangle of the road with its friction: x, y in the road frame [m] (x along the car's
    initial heading, y to its left, the car's CG starts at the origin), s the distance the CG
    has travelled [m]. A bound left out is open: ``{y_min: 0, mu: 0.8}`` is the left half of
    the road (split-mu), ``{s_min: 150, mu: 0.2}`` everything once the CG has travelled 150 m
    (all four wheels at once, wherever the path went). A wheel's friction is the last patch
    that holds its contact point (the wheel centre), else the scenario's ``mu``."""

    mu: float = Field(gt=0.0, le=1.5)
    x_min: float | None = None
    x_max: float | None = None
    y_min: float | None = None
    y_max: float | None = None
    s_min: float | None = Field(default=None, ge=0.0)
    s_max: float | None = Field(default=None, ge=0.0)

    @model_validator(mode="after")
    def _holds_a_point(self) -> Patch:
        for axis in "xys":
            lo, hi = getattr(self, f"{axis}_min"), getattr(self, f"{axis}_max")
            if lo is not None and hi is not None and not lo < hi:
                raise ValueError(
                    f"{axis}_min {lo:g} must be below {axis}_max {hi:g}: the patch would "
                    "hold no point"
                )
        return self


class Road(Strict):
    """Friction patches on top of the scenario's uniform ``mu``."""

    patches: list[Patch] = Field(min_length=1, max_length=MAX_PATCHES)


DeviationReference = Literal["nominal", "entry_line", "initial_circle", "driver_path"]


class Scenario(Strict):
    """One driving situation. ``speed_kmh`` initial speed, free rolling, straight (``start:
    straight``) or in the steady turn of the steering's angle at t = 0 (``start: steady``);
    ``mu`` the road's friction, with ``road`` patches of other friction on it. The steer comes
    from an open-loop ``steering`` profile or from a ``driver`` who follows a path.

    ``deviation_reference``, what the path deviation is measured from: ``nominal`` (the car's
    own path until braking starts, then the reference model's), ``entry_line`` (the straight
    line of the initial heading through the start), ``initial_circle`` (the circle the car
    runs at t = 0), ``driver_path`` (the driver's reference path). Default: the driver's path
    with a driver, else nominal."""

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")
    # first after the name: a bad manoeuvre is the error reported, not the keys it would set
    manoeuvre: Manoeuvre | None = None
    speed_kmh: float = Field(default=100.0, gt=5.0, le=250.0)
    mu: float = Field(default=0.3, ge=0.05, le=1.5)
    road: Road | None = None
    start: Literal["straight", "steady"] = "straight"
    steering: Steering | None = None
    driver: PreviewDriver | None = None
    braking: BrakingProfile
    duration: float = Field(default=20.0, gt=0.0, le=600.0)
    deviation_reference: DeviationReference | None = None

    @model_validator(mode="before")
    @classmethod
    def _from_template(cls, data: Any) -> Any:
        """A manoeuvre sets the scenario's keys of :data:`workbench.sim.manoeuvres.DERIVED`."""
        if not isinstance(data, dict) or data.get("manoeuvre") is None:
            return data
        given = [key for key in DERIVED if key in data]
        if given:
            raise ValueError(
                f"{given} are set by the manoeuvre; give them as the manoeuvre's parameters "
                "or leave out 'manoeuvre'"
            )
        try:
            manoeuvre = TypeAdapter(Manoeuvre).validate_python(data["manoeuvre"])
        except ValidationError:  # reported by the field's own validation, with its key path
            return data
        return {**data, "manoeuvre": manoeuvre, **manoeuvre.scenario_fields()}

    def source(self) -> dict[str, Any]:
        """The scenario as written: without the keys a manoeuvre sets (what sweeps edit)."""
        data = self.model_dump(exclude_none=True)
        if self.manoeuvre is None:
            return data
        return {k: v for k, v in data.items() if k not in DERIVED}

    @model_validator(mode="after")
    def _steered(self) -> Scenario:
        if (self.steering is None) == (self.driver is None):
            raise ValueError("give exactly one of steering (open loop) and driver")
        if self.driver is not None and self.start == "steady":
            raise ValueError("start: steady needs an open-loop steering profile, not a driver")
        if self.deviation_reference == "driver_path" and self.driver is None:
            raise ValueError("deviation_reference: driver_path needs a driver")
        if self.braking.decel > 0.0 and self.braking.t_start >= self.duration:
            raise ValueError(
                f"braking.t_start {self.braking.t_start:g} s is not before the end of the run "
                f"(duration {self.duration:g} s): the car would never brake (a run without "
                "braking has decel 0)"
            )
        steering = self.steering
        if isinstance(steering, SteeringProfile) and steering.t_start >= self.duration:
            raise ValueError(
                f"steering.t_start {steering.t_start:g} s is not before the end of the run "
                f"(duration {self.duration:g} s): the steering would never start"
            )
        return self

    @property
    def deviation_from(self) -> str:
        """The deviation reference in force (see the class docstring)."""
        if self.deviation_reference is not None:
            return self.deviation_reference
        return "driver_path" if self.driver is not None else "nominal"


def road_vector(scenario: Scenario) -> np.ndarray:
    """The road as the closed loop takes it: [mu, then per patch x_min, x_max, y_min, y_max,
    s_min, s_max, mu], :data:`MAX_PATCHES` patches (unused ones hold no point)."""
    rows = np.tile([FAR, -FAR, FAR, -FAR, FAR, -FAR, 0.0], (MAX_PATCHES, 1))
    for i, patch in enumerate(scenario.road.patches if scenario.road else []):
        bounds = [getattr(patch, name) for name in PATCH_FIELDS[:-1]]
        rows[i] = [
            (-FAR if k % 2 == 0 else FAR) if b is None else b for k, b in enumerate(bounds)
        ] + [patch.mu]
    return np.r_[scenario.mu, rows.ravel()]


def _ramp(t: float, t_start: float, ramp_s: float) -> float:
    return min(max((t - t_start) / ramp_s, 0.0), 1.0)


@dataclass(frozen=True)
class Driver:
    """The scenario with delta_0 resolved: steering and braking demand as functions of time;
    ``x0`` the plant's initial state when the run starts in a steady turn."""

    scenario: Scenario
    delta_0: float  # [rad]
    x0: np.ndarray | None = None

    @property
    def speed(self) -> float:
        """Initial speed [m/s]."""
        return self.scenario.speed_kmh / 3.6

    def steer(self, t: float) -> float:
        """Open-loop front wheel steer angle [rad] at time t [s] (0 with a driver model,
        who steers from the state: :meth:`follower`)."""
        steering = self.scenario.steering
        return 0.0 if steering is None else steering.angle(t, self.delta_0)

    def follower(self, wheelbase: float, sample_time: float) -> PathFollower | None:
        """A fresh path follower for one run, or None for open-loop steering."""
        spec = self.scenario.driver
        return None if spec is None else PathFollower(spec, wheelbase, sample_time)

    def decel(self, t: float) -> float:
        """Demanded deceleration [m/s^2] at time t [s]."""
        b = self.scenario.braking
        return b.decel * _ramp(t, b.t_start, b.ramp_s)

    @property
    def braking_start(self) -> float:
        """Time the braking command starts [s]."""
        return self.scenario.braking.t_start


def resolve_driver(car: CarModel, scenario: Scenario) -> Driver:
    """Resolve the steer amplitude: delta_0 (solving the steady turn if it is given as a
    lateral acceleration or a radius), or the sine with dwell's amplitude (from A); with
    ``start: steady``, the steady turn the car starts in."""
    driver = _resolve_amplitude(car, scenario)
    if scenario.start == "straight":
        return driver
    steady = SteadyStateSolver(car.vehicle, car.plant).at_steer(
        driver.speed, driver.steer(0.0), scenario.mu
    )
    return Driver(scenario, driver.delta_0, steady.x)


def _resolve_amplitude(car: CarModel, scenario: Scenario) -> Driver:
    s, speed, g = scenario.steering, scenario.speed_kmh / 3.6, car.params.vehicle.g
    if s is None:
        return Driver(scenario, 0.0)
    if isinstance(s, SineWithDwell):
        if s.amplitude_rad is not None:
            return Driver(scenario, s.amplitude_rad)
        a_y: float = s.A_lateral_accel or 0.3 * G_STANDARD
        if s.A_lateral_accel_fraction is not None:
            a_y = s.A_lateral_accel_fraction * scenario.mu * g
        amplitude = s.amplitude_A
        assert amplitude is not None  # the validator asks for exactly one of the two
        return Driver(scenario, amplitude * _steady_delta(car, scenario, a_y))
    if s.delta_0 is not None:
        return Driver(scenario, s.delta_0)
    if s.radius_m is not None:
        return Driver(scenario, _steady_delta(car, scenario, speed**2 / s.radius_m))
    fraction = s.lateral_accel_fraction
    assert fraction is not None  # the validator asks for exactly one of the three
    return Driver(scenario, _steady_delta(car, scenario, fraction * scenario.mu * g))


def _steady_delta(car: CarModel, scenario: Scenario, a_y: float) -> float:
    """The front wheel angle of steady cornering at ``a_y`` [m/s^2] at the initial speed."""
    steady = SteadyStateSolver(car.vehicle, car.plant).at_lateral_acceleration(
        scenario.speed_kmh / 3.6, a_y, scenario.mu
    )
    return steady.delta
