"""Standard manoeuvres as named, parameterised scenario templates, with the standards' outputs.

A scenario with ``manoeuvre: {kind: ..., ...}`` gets its speed, friction, road, steering or
driver, braking, duration and deviation reference from the template; the rest of the scenario
(its name) stays the user's. Every template computes its standard's outputs from the time
series (:meth:`outputs`) and, where the standard has a limit and the run follows its conditions,
a verdict. Runs off the standard's conditions (low friction) are labelled "-style": same
metrics, no verdict. Numbers from the standards and their sources: :mod:`workbench.sim.standards`.

- ``iso7975``: ISO 7975:2019, braking in a turn, open loop: "how the steady-state circular
  response of a vehicle is altered by a braking action only" (its scope). The car starts in the
  steady turn of ``radius_m`` at ``lateral_accel`` [m/s^2] (default 5.0, 100 m: the values
  commonly cited for the standard, NOT confirmed from its text) or, "-style",
  ``lateral_accel_fraction`` of mu g; steering held; braking from 1 s at ``decel``. A test
  method, not a requirement: no verdict.
- ``sine_with_dwell``: FMVSS 126's steer (:class:`workbench.sim.scenarios.SineWithDwell`) from 80
  km/h, with lift-off regeneration: the motor's coast request ``coast_decel`` (ASSUMED 1.0
  m/s^2, ~0.1 g, an ordinary EV's lift-off setting) from the beginning of steer, so the
  controllers' allocation matters. Verdict on mu >= 0.9 with A at 0.3 g only.
- ``split_mu``: straight braking with the left and right wheels on different friction, from 100
  km/h, with the preview driver holding the lane, in the manner of ISO 14512 (its conditions are
  not reproduced; no verdict).
- ``friction_drop``: the paper's turn (0.6 x 0.3 g at 100 km/h from 3 s: the paper's steer,
  whatever the friction; braking from 14 s) with the road's friction falling from
  ``mu_before`` to ``mu_after`` once the car has travelled ``drop_at_m``; no standard, no
  verdict. Its settling time: from the drop until |r - r_des| stays below
  :data:`YAW_SETTLE_RAD_S` (0.01 rad/s) to the end of the run.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import Annotated, Any, Literal

import numpy as np
import pandas as pd
from pydantic import Field, Tag, model_validator

from models.parameters import VehicleParams
from workbench.config import Strict, by_kind
from workbench.sim.driver import PreviewDriver
from workbench.sim.standards import (
    G_STANDARD,
    iso7975_yaw_ratio,
    settling_time,
    sine_with_dwell_outputs,
    sine_with_dwell_verdict,
    steady_before,
    value_at,
)

HIGH_FRICTION = 0.9  # the standards' dry, high-friction surface: mu at least this
YAW_SETTLE_RAD_S = 0.01  # friction drop: |r - r_des| below this for good (0.57 deg/s)
# the scenario keys a template sets (a scenario with a manoeuvre may not set them itself)
DERIVED = ("speed_kmh", "mu", "road", "start", "steering", "driver", "braking", "duration",
           "deviation_reference")  # fmt: skip


class _Template(Strict):
    @abstractmethod
    def scenario_fields(self) -> dict[str, Any]:
        """The scenario's keys the template sets (see :data:`DERIVED`)."""

    @property
    @abstractmethod
    def standard(self) -> str:
        """The standard the run follows, or its name with "-style" when it does not."""

    @abstractmethod
    def outputs(self, trace: pd.DataFrame, vehicle: VehicleParams) -> dict[str, float]:
        """The standard's outputs of one run of ``vehicle`` [SI; angles in deg where the name
        says so]."""

    @property
    def judged(self) -> bool:
        """Whether the standard has limits and the run follows its conditions."""
        return False

    def verdict(self, outputs: dict[str, float]) -> bool:
        """Pass or fail by the standard's limits (only where :attr:`judged`)."""
        raise ValueError(f"{self.standard} has no limits to judge a run by")


class ISO7975(_Template):
    """Braking in a turn (see the module docstring)."""

    kind: Literal["iso7975"]
    radius_m: float = Field(default=100.0, ge=10.0, le=1000.0)
    lateral_accel: float | None = Field(default=None, gt=0.0, le=12.0)
    lateral_accel_fraction: float | None = Field(default=None, gt=0.0, lt=0.95)
    mu: float = Field(default=1.0, ge=0.05, le=1.5)
    decel: float = Field(ge=0.0, le=10.0)
    brake_onset_s: float = Field(default=1.0, ge=0.5, le=10.0)
    brake_ramp_s: float = Field(default=0.2, gt=0.0, le=2.0)

    @model_validator(mode="after")
    def _one(self) -> ISO7975:
        if self.lateral_accel is not None and self.lateral_accel_fraction is not None:
            raise ValueError("give at most one of lateral_accel and lateral_accel_fraction")
        return self

    @property
    def a_y(self) -> float:
        """The steady lateral acceleration of the initial circle [m/s^2]."""
        if self.lateral_accel_fraction is not None:
            return self.lateral_accel_fraction * self.mu * G_STANDARD
        return 5.0 if self.lateral_accel is None else self.lateral_accel

    def scenario_fields(self) -> dict[str, Any]:
        speed = math.sqrt(self.a_y * self.radius_m)
        return {
            "speed_kmh": 3.6 * speed,
            "mu": self.mu,
            "start": "steady",
            "steering": {"kind": "hold", "radius_m": self.radius_m},
            "braking": {
                "t_start": self.brake_onset_s,
                "ramp_s": self.brake_ramp_s,
                "decel": self.decel,
            },
            "duration": self.brake_onset_s + 3.0,
            "deviation_reference": "initial_circle",
        }

    @property
    def standard(self) -> str:
        styled = self.mu < HIGH_FRICTION or self.lateral_accel_fraction is not None
        return "ISO 7975-style" if styled else "ISO 7975"

    def outputs(self, trace: pd.DataFrame, vehicle: VehicleParams) -> dict[str, float]:
        t, onset = trace["t"].to_numpy(), self.brake_onset_s
        at = onset + 1.0
        beta = np.degrees(np.arctan2(trace["v"].to_numpy(), trace["u_f"].to_numpy()))
        a_y = trace["a_y"].to_numpy()
        steady_a_y = steady_before(t, a_y, onset)
        return {
            "yaw_rate_ratio_1s": iso7975_yaw_ratio(t, trace["r"].to_numpy(), onset),
            "sideslip_1s_deg": value_at(t, beta, at),
            "lateral_accel_1s": value_at(t, a_y, at),
            "lateral_accel_ratio_1s": value_at(t, a_y, at) / steady_a_y,
            "mean_decel_1s": _mean_decel(trace, onset, at),
        }


class SineWithDwellManoeuvre(_Template):
    """FMVSS 126's sine with dwell (see the module docstring)."""

    kind: Literal["sine_with_dwell"]
    amplitude_A: float = Field(gt=0.0, le=20.0)
    speed_kmh: float = Field(default=80.0, gt=5.0, le=250.0)
    mu: float = Field(default=1.0, ge=0.05, le=1.5)
    A_lateral_accel_fraction: float | None = Field(default=None, gt=0.0, lt=0.95)
    direction: Literal["left", "right"] = "left"
    coast_decel: float = Field(default=1.0, ge=0.0, le=5.0)
    t_start: float = Field(default=1.0, ge=0.5, le=10.0)

    def _steering(self) -> dict[str, Any]:
        steering = {"kind": "sine_with_dwell", "t_start": self.t_start,
                    "amplitude_A": self.amplitude_A, "direction": self.direction}  # fmt: skip
        if self.A_lateral_accel_fraction is not None:
            steering["A_lateral_accel_fraction"] = self.A_lateral_accel_fraction
        return steering

    @property
    def completion(self) -> float:
        """Time of the steer's completion (end of the dwell) [s]."""
        return self.t_start + 1.0 / 0.7 + 0.5

    def scenario_fields(self) -> dict[str, Any]:
        return {
            "speed_kmh": self.speed_kmh,
            "mu": self.mu,
            "steering": self._steering(),
            "braking": {"t_start": self.t_start, "ramp_s": 0.3, "decel": self.coast_decel},
            "duration": self.completion + 2.0,
            "deviation_reference": "entry_line",
        }

    @property
    def standard(self) -> str:
        follows = (
            self.mu >= HIGH_FRICTION
            and self.A_lateral_accel_fraction is None
            and abs(self.speed_kmh - 80.0) <= 2.0
        )
        return "FMVSS 126" if follows else "FMVSS 126-style"

    def outputs(self, trace: pd.DataFrame, vehicle: VehicleParams) -> dict[str, float]:
        sign = 1.0 if self.direction == "left" else -1.0
        t, r, x, y, psi = (trace[c].to_numpy() for c in ("t", "r", "x", "y", "psi"))
        out = sine_with_dwell_outputs(t, r, x, y, psi, self.t_start, 0.7, self.completion, sign)
        return out | _peak_steer(trace, vehicle) | {"steer_completion_s": self.completion}

    @property
    def judged(self) -> bool:
        return self.standard == "FMVSS 126"

    def verdict(self, outputs: dict[str, float]) -> bool:
        return sine_with_dwell_verdict(outputs, self.amplitude_A)


class SplitMu(_Template):
    """Split-friction straight braking with the lane-keeping driver (module docstring)."""

    kind: Literal["split_mu"]
    mu_left: float = Field(default=0.8, gt=0.0, le=1.5)
    mu_right: float = Field(default=0.2, ge=0.05, le=1.5)
    speed_kmh: float = Field(default=100.0, gt=5.0, le=250.0)
    decel: float = Field(ge=0.0, le=10.0)
    brake_onset_s: float = Field(default=1.0, ge=0.0, le=10.0)
    braking_s: float = Field(default=5.0, gt=0.0, le=60.0)
    driver: dict[str, Any] = Field(default_factory=dict)  # PreviewDriver overrides

    @model_validator(mode="after")
    def _driver(self) -> SplitMu:
        PreviewDriver.model_validate(self._driver_fields())
        return self

    def _driver_fields(self) -> dict[str, Any]:
        return {"kind": "preview", "path": {"kind": "lane"}} | self.driver

    def scenario_fields(self) -> dict[str, Any]:
        return {
            "speed_kmh": self.speed_kmh,
            "mu": self.mu_right,
            "road": {"patches": [{"y_min": 0.0, "mu": self.mu_left}]},
            "driver": self._driver_fields(),
            "braking": {"t_start": self.brake_onset_s, "ramp_s": 0.3, "decel": self.decel},
            "duration": self.brake_onset_s + self.braking_s,
        }

    @property
    def standard(self) -> str:
        return "ISO 14512-style"

    def outputs(self, trace: pd.DataFrame, vehicle: VehicleParams) -> dict[str, float]:
        t = trace["t"].to_numpy()
        braking = t >= self.brake_onset_s
        psi = trace["psi"].to_numpy()
        return _peak_steer(trace, vehicle) | {
            "peak_yaw_rate": float(np.abs(trace["r"].to_numpy()[braking]).max()),
            "heading_change_deg": math.degrees(float(np.abs(psi[braking] - psi[0]).max())),
            "peak_lateral_deviation_m": float(np.abs(trace["y"].to_numpy()).max()),
            "mean_decel": _mean_decel(trace, self.brake_onset_s, t[-1]),
        }


class FrictionDrop(_Template):
    """The paper's turn and braking as the friction falls (module docstring)."""

    kind: Literal["friction_drop"]
    mu_before: float = Field(default=0.5, gt=0.0, le=1.5)
    mu_after: float = Field(default=0.2, gt=0.0, le=1.5)
    drop_at_m: float = Field(default=400.0, ge=0.0)
    decel: float = Field(ge=0.0, le=10.0)
    speed_kmh: float = Field(default=100.0, gt=5.0, le=250.0)
    # the paper's turn: 0.6 mu g on the paper's mu = 0.3, whatever the friction here
    lateral_accel_fraction: float = Field(default=0.6, gt=0.0, lt=0.95)
    turn_mu: float = Field(default=0.3, gt=0.0, le=1.5)

    @model_validator(mode="after")
    def _holdable(self) -> FrictionDrop:
        if self.lateral_accel_fraction * self.turn_mu >= 0.95 * self.mu_before:
            raise ValueError("the turn's lateral acceleration must be below 0.95 mu_before g")
        return self

    def scenario_fields(self) -> dict[str, Any]:
        return {
            "speed_kmh": self.speed_kmh,
            "mu": self.mu_before,
            "road": {"patches": [{"s_min": self.drop_at_m, "mu": self.mu_after}]},
            "steering": {
                "t_start": 3.0,
                "ramp_s": 1.0,
                "lateral_accel_fraction": self.lateral_accel_fraction
                * self.turn_mu
                / self.mu_before,
            },
            "braking": {"t_start": 14.0, "ramp_s": 0.5, "decel": self.decel},
            "duration": 20.0,
        }

    @property
    def standard(self) -> str:
        return "no standard"

    def outputs(self, trace: pd.DataFrame, vehicle: VehicleParams) -> dict[str, float]:
        t = trace["t"].to_numpy()
        dropped = trace["s_path"].to_numpy() >= self.drop_at_m
        t_drop = float(t[np.argmax(dropped)]) if dropped.any() else math.nan
        error = np.abs(trace["r"].to_numpy() - trace["r_des"].to_numpy())
        return {
            "drop_time_s": t_drop,
            "yaw_settling_s": settling_time(t, error, t_drop, YAW_SETTLE_RAD_S),
        }


def _peak_steer(trace: pd.DataFrame, vehicle: VehicleParams) -> dict[str, float]:
    """The largest front wheel angle of the run [deg], and at the hand wheel."""
    peak = math.degrees(float(np.abs(trace["delta"]).max()))
    return {"peak_steer_deg": peak, "peak_handwheel_deg": peak * vehicle.steering_ratio}


def _mean_decel(trace: pd.DataFrame, start: float, end: float) -> float:
    """Mean deceleration [m/s^2] between ``start`` and ``end``: the drop of the CG's speed
    over the time."""
    t = trace["t"].to_numpy()
    speed = np.hypot(trace["u_f"].to_numpy(), trace["v"].to_numpy())
    end = min(end, float(t[-1]))
    if end <= start:
        return math.nan
    return (value_at(t, speed, start) - value_at(t, speed, end)) / (end - start)


Manoeuvre = Annotated[
    Annotated[ISO7975, Tag("iso7975")]
    | Annotated[SineWithDwellManoeuvre, Tag("sine_with_dwell")]
    | Annotated[SplitMu, Tag("split_mu")]
    | Annotated[FrictionDrop, Tag("friction_drop")],
    by_kind(),
]
MANOEUVRES = ("iso7975", "sine_with_dwell", "split_mu", "friction_drop")
# the summary's columns of the standards' outputs (NaN where a manoeuvre has no such output)
STANDARD_COLUMNS = [
    "manoeuvre", "standard", "verdict", "yaw_rate_ratio_1s", "sideslip_1s_deg",
    "lateral_accel_1s", "lateral_accel_ratio_1s", "mean_decel_1s", "first_yaw_peak",
    "yaw_ratio_1s", "yaw_ratio_1.75s", "lateral_displacement_m", "steer_completion_s",
    "peak_steer_deg", "peak_handwheel_deg",
    "peak_yaw_rate", "heading_change_deg", "peak_lateral_deviation_m", "mean_decel",
    "drop_time_s", "yaw_settling_s",
]  # fmt: skip
