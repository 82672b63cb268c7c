"""What a controller knows: the information condition of a run, and the chain that produces it.

The paper's Figure 5: sensors -> Vehicle State Estimator -> supervisor -> controller. At every
sample the :class:`InformationChain` takes the plant's true signals through the sensors
(:mod:`workbench.sim.sensors`), runs the VSE (:mod:`controllers.vse`) when the condition needs it,
and hands the controller the reduced state, the steer angle and the friction of the condition,
with the supervisor's references computed from them (:mod:`controllers.supervisor`):

- ``state: truth`` the plant's state and steer angle; ``estimated`` the VSE's estimate and the
  measured steer angle.
- ``mu: truth`` the road's friction: on a road of patches the mean of the four wheels'
  frictions (every family's model takes one mu for the four wheels); ``estimated`` the VSE's
  friction state; ``believed`` a fixed value (``mu_believed``) or a factor on the road's
  friction at the start (``mu_believed_factor``).
- ``controller_params``: a parameter override file for the ECU's own model (controllers, VSE,
  supervisor): the plant, the nominal path and the energy bound keep the true car.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from controllers.base import Reference
from controllers.supervisor import Supervisor
from controllers.vse import ESTIMATED, MEASUREMENTS, VSE, VSETuning
from models.build import CarModel
from models.layout import WHEEL_SPEEDS, Reduced
from models.parameters import SensorSet
from workbench.sim.closed_loop import APPLIED, Sim
from workbench.sim.scenarios import Strict
from workbench.sim.sensors import (
    MEASURED,
    WHEEL_SPEED_NAMES,
    Sensors,
    delay_samples,
    true_signals,
)

# the time-series columns the chain adds: measurements, estimates, the filter's diagnostics
# (NEES of the posterior of the measurement instant, over the estimated states; NIS; rejected
# rows) and what the controller was handed
INFO_COLUMNS = [
    *(f"{name}_meas" for name in MEASURED),
    *(f"{name}_est" for name in ESTIMATED),
    "mu_std_est",
    "nees",
    "nis",
    "vse_rejected",
    "mu_used",
    "r_des_used",
]
_ROWS = [MEASURED.index(name) for name in MEASUREMENTS]  # the VSE's rows of the measurements


class Information(Strict):
    """One information condition (see the module docstring)."""

    state: Literal["truth", "estimated"] = "truth"
    mu: Literal["truth", "estimated", "believed"] = "truth"
    mu_believed: float | None = Field(default=None, ge=0.05, le=1.5)
    mu_believed_factor: float | None = Field(default=None, gt=0.0, le=5.0)
    controller_params: str | None = None  # relative to the study file

    @model_validator(mode="after")
    def _believed(self) -> Information:
        given = (self.mu_believed is not None) + (self.mu_believed_factor is not None)
        if self.mu == "believed" and given != 1:
            raise ValueError("mu: believed needs exactly one of mu_believed, mu_believed_factor")
        if self.mu != "believed" and given:
            raise ValueError("mu_believed and mu_believed_factor need mu: believed")
        return self

    @property
    def uses_estimator(self) -> bool:
        """Whether the condition runs the VSE (an estimated state or friction)."""
        return self.state == "estimated" or self.mu == "estimated"

    def mu_known(self, road_mu: float) -> float | None:
        """The friction the car is told, or None when it estimates it."""
        if self.mu == "truth":
            return road_mu
        if self.mu == "believed" and self.mu_believed is not None:
            return self.mu_believed
        if self.mu == "believed" and self.mu_believed_factor is not None:
            return self.mu_believed_factor * road_mu
        return None


@dataclass(frozen=True)
class Knowledge:
    """What the controller is handed at one sample."""

    z: np.ndarray  # reduced state [u_f, v, r, phi, dphi]
    reference: Reference
    log: np.ndarray  # the INFO_COLUMNS values of the sample


class InformationChain:
    """Sensors, VSE and supervisor for one run (see the module docstring)."""

    def __init__(
        self,
        information: Information,
        ecu: CarModel,
        sensors: SensorSet,
        estimator: VSETuning,
        sample_time: float,
        supervisor: Supervisor | None = None,
        vse: VSE | None = None,
    ) -> None:
        """``vse``: a filter already built for this ECU and estimator (else one is built)."""
        self.information = information
        self.sensor_set = sensors
        self.sample_time = sample_time
        self.supervisor = supervisor or Supervisor(ecu)
        self.vse: VSE | None = None
        if information.uses_estimator:
            # the filter runs as far behind as its slowest measurement (the ECU knows its sensors)
            specs = [sensors.a_x, sensors.a_y, sensors.r, sensors.omega, sensors.delta]
            latency = max(delay_samples(s, sample_time) for s in specs)
            self.vse = vse or VSE(ecu, estimator, sample_time, latency)

    def start(self, samples: int, seed: int, road_mu: float) -> None:
        """Prepare a run of ``samples`` samples from friction ``road_mu``; noise from ``seed``."""
        self.sensors = Sensors(self.sensor_set, self.sample_time, samples, seed)
        # a believed friction is fixed at the start (a factor applies to the starting road)
        self.mu_told = self.information.mu_known(road_mu)
        self.truth: list[np.ndarray] = []
        self.u_prev = np.zeros(5)

    def observe(
        self,
        k: int,
        s: np.ndarray,
        out: np.ndarray,
        decel_cmd: float,
        road_mu: float,
        abs_active: tuple[bool, bool, bool, bool] = (False, False, False, False),
        reported: bool = False,
    ) -> Knowledge:
        """What the controller knows at sample ``k`` from the plant's state ``s``, its outputs,
        the road's friction now and the brake ECU's ABS flags from the bus; ``reported``: the
        brake system reports its actuators' torques (the VSE takes them, not its model)."""
        self.mu_known = road_mu if self.information.mu == "truth" else self.mu_told
        self.sensors.measure(k, true_signals(s, out))
        held = self.sensors.latest(k)
        z_true = s[: Reduced.size()].copy()
        z, delta = z_true, float(s[Sim.delta])
        omega = s[WHEEL_SPEEDS]
        estimates = np.full(len(ESTIMATED) + 4, np.nan)
        if self.vse is not None:
            u_reported = s[APPLIED] if reported else None
            estimate = self._estimate(self.vse, k, z_true, held, road_mu, u_reported)
            x, std = estimate.x, estimate.std
            estimates = np.r_[x, std[-1], self._nees(estimate, k - self.vse.latency), estimate.nis,
                              estimate.rejected]  # fmt: skip
            if self.information.state == "estimated":
                z, delta = x[: Reduced.size()].copy(), float(held[MEASURED.index("delta")])
                omega = held[[MEASURED.index(n) for n in WHEEL_SPEED_NAMES]]
        mu = self.mu_known if self.mu_known is not None else float(estimates[len(ESTIMATED) - 1])
        reference = self.supervisor.reference(
            k * self.sample_time, delta, decel_cmd, float(z[Reduced.u_f]), mu, float(s[Sim.soc]),
            abs_active, _four(omega),
        )  # fmt: skip
        log = np.concatenate((held, estimates, (mu, reference.r_des)))
        return Knowledge(z, reference, log)

    def commanded(self, torques: np.ndarray) -> None:
        """The command the controller sent at this sample (the VSE's input at the next)."""
        self.u_prev = np.asarray(torques, dtype=float).copy()

    def _estimate(
        self,
        vse: VSE,
        k: int,
        z_true: np.ndarray,
        held: np.ndarray,
        road_mu: float,
        u_reported: np.ndarray | None,
    ):
        self.truth.append(np.r_[z_true, road_mu])
        delta_index = MEASURED.index("delta")
        if k == 0:
            speeds = held[[MEASURED.index(n) for n in MEASUREMENTS[3:]]]
            vse.reset(
                float(np.mean(speeds)) * vse.car.params.vehicle.R,
                float(held[delta_index]),
                self.mu_known,
            )
        m = k - vse.latency
        taken = self.sensors.at(m)
        available = self.sensors.taken(m)[_ROWS]
        delta_m = taken[delta_index] if np.isfinite(taken[delta_index]) else held[delta_index]
        return vse.step(taken[_ROWS], available, float(delta_m), float(held[delta_index]),
                        self.u_prev, self.mu_known, u_reported)  # fmt: skip

    def _nees(self, estimate, m: int) -> float:
        """NEES of the posterior of measurement instant ``m`` over the estimated states."""
        if m < 0 or not np.isfinite(estimate.nis):
            return np.nan
        truth = self.truth[m]
        dims = len(ESTIMATED) if self.mu_known is None else Reduced.size()
        error = (estimate.x_post - truth)[:dims]
        return float(error @ np.linalg.solve(estimate.P_post[:dims, :dims], error))


def _four(values: np.ndarray) -> tuple[float, float, float, float] | None:
    """Four finite values as a tuple (the wheel speeds the car knows), or None where any is
    missing (no measurement yet)."""
    if not np.all(np.isfinite(values)):
        return None
    a, b, c, d = (float(v) for v in values)
    return a, b, c, d
