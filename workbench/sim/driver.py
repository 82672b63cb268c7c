"""A driver who steers: reference paths and a single-point preview path follower.

The model is the single-point preview ("look-ahead") driver in the line of Kondo (1953), as
reviewed by Plöchl & Edelmann, "Driver models in automobile dynamics application", Vehicle
System Dynamics 45 (2007) 699-741: the driver looks at the reference path a preview distance
ahead and steers in proportion to where that point lies across the car's heading. The gain is
written in the form of pure pursuit (Coulter, "Implementation of the pure pursuit path
tracking algorithm", CMU-RI-TR-92-01, 1992): front wheel angle = ``gain`` x 2 L e / d^2, e the
aim point's lateral offset in the car's axes [m], d its distance [m], L the wheelbase. With
``gain`` 1 a car without slip on a circle holds it exactly (delta = L / R); a real car's
understeer asks for more steer, which a pure preview driver only finds from an offset, so the
driver runs slightly inside a circle (measured in tests/test_driver_model.py). The driver acts
after a reaction delay and moves the wheel at most at its steering-rate limit.

Paths are in the road frame (x along the car's initial heading, y to its left, the CG starts at
the origin). Sign conventions as :mod:`models.layout`.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, Tag, model_validator

from workbench.config import Strict, by_kind


class Lane(Strict):
    """A straight lane along x at ``y_m`` [m]."""

    kind: Literal["lane"]
    y_m: float = Field(default=0.0, ge=-50.0, le=50.0)

    def point(self, s: float) -> tuple[float, float]:
        """The path's point [m] at arc length ``s`` [m]."""
        return s, self.y_m

    def arc_length(self, x: float, y: float, s_hint: float) -> float:
        """Arc length [m] of the path's point nearest (x, y)."""
        return x

    def distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Distance [m] of each (x, y) to the path."""
        return np.abs(np.asarray(y) - self.y_m)


class Circle(Strict):
    """A straight entry along the x axis for ``entry_m`` [m], then a circle of ``radius_m``
    [m] tangent to it (> 0 turns left), as often as the run goes round."""

    kind: Literal["circle"]
    radius_m: float
    entry_m: float = Field(default=30.0, ge=0.0, le=1000.0)

    @model_validator(mode="after")
    def _radius(self) -> Circle:
        if abs(self.radius_m) < 5.0:
            raise ValueError("radius_m must be at least 5 m in magnitude")
        return self

    @property
    def centre(self) -> tuple[float, float]:
        """The circle's centre [m] (the entry line runs along y = 0 to x = entry_m)."""
        return self.entry_m, self.radius_m

    def point(self, s: float) -> tuple[float, float]:
        """The path's point [m] at arc length ``s`` [m]."""
        if s <= self.entry_m:
            return s, 0.0
        R = self.radius_m
        theta = (s - self.entry_m) / abs(R)
        return self.entry_m + abs(R) * math.sin(theta), R - R * math.cos(theta)

    def arc_length(self, x: float, y: float, s_hint: float) -> float:
        """Arc length [m] of the path's point nearest (x, y), ``s_hint`` the previous one."""
        if s_hint <= self.entry_m and x <= self.entry_m:
            return x
        cx, cy = self.centre
        R = abs(self.radius_m)
        turn = math.copysign(1.0, self.radius_m)
        theta = math.atan2(x - cx, -(y - cy) * turn)  # 0 at the tangent point
        laps = round(((s_hint - self.entry_m) / R - theta) / (2 * math.pi))
        return self.entry_m + R * max(theta + 2 * math.pi * laps, 0.0)

    def distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Distance [m] of each (x, y) to the path."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        cx, cy = self.centre
        on_entry = np.hypot(np.fmax(x - self.entry_m, 0.0), y)
        return np.fmin(on_entry, np.abs(np.hypot(x - cx, y - cy) - abs(self.radius_m)))


Path = Annotated[
    Annotated[Lane, Tag("lane")] | Annotated[Circle, Tag("circle")],
    by_kind(),
]


class PreviewDriver(Strict):
    """The single-point preview driver (see the module docstring). Defaults ASSUMED, within
    the ranges the review above reports for ordinary drivers: preview time 1.0 s, reaction
    delay 0.15 s (McRuer's crossover model puts a driver's effective delay at 0.1-0.2 s);
    the rate limit, 0.6 rad/s of front wheel angle, is ~550 deg/s at the hand wheel with a 16:1
    steering ratio, an emergency steer's rate."""

    kind: Literal["preview"]
    path: Path
    preview_s: float = Field(default=1.0, gt=0.0, le=5.0)
    preview_min_m: float = Field(default=5.0, gt=0.0, le=100.0)
    gain: float = Field(default=1.0, gt=0.0, le=10.0)
    delay_s: float = Field(default=0.15, ge=0.0, le=1.0)
    rate_limit: float = Field(default=0.6, gt=0.0, le=10.0)  # front wheel [rad/s]
    max_steer: float = Field(default=0.3, gt=0.0, le=0.6)  # front wheel [rad]


class PathFollower:
    """One run of a :class:`PreviewDriver`: call :meth:`rate` once per sample."""

    def __init__(self, spec: PreviewDriver, wheelbase: float, sample_time: float) -> None:
        self.spec, self.L, self.Ts = spec, wheelbase, sample_time
        steps = round(spec.delay_s / sample_time)
        self._queue: deque[float] = deque([0.0] * steps)
        self._s = 0.0

    def aim(self, x: float, y: float, psi: float, speed: float) -> float:
        """The steer the driver decides on now [rad], before delay and rate limit."""
        spec = self.spec
        self._s = spec.path.arc_length(x, y, self._s)
        d = max(spec.preview_s * speed, spec.preview_min_m)
        px, py = spec.path.point(self._s + d)
        lateral = -(px - x) * math.sin(psi) + (py - y) * math.cos(psi)
        distance2 = max((px - x) ** 2 + (py - y) ** 2, 1e-6)
        steer = spec.gain * 2.0 * self.L * lateral / distance2
        return min(max(steer, -spec.max_steer), spec.max_steer)

    def rate(self, x: float, y: float, psi: float, speed: float, delta: float) -> float:
        """Steer rate [rad/s] over the next sample: towards the decision of ``delay_s`` ago,
        within the rate limit."""
        self._queue.append(self.aim(x, y, psi, speed))
        target = self._queue.popleft()
        limit = self.spec.rate_limit
        return min(max((target - delta) / self.Ts, -limit), limit)
