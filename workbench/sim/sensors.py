"""The car's sensors in the simulated world: noisy, biased, quantised, delayed measurements.

At every controller sample the simulator hands :meth:`Sensors.measure` the plant's true signals
(:data:`MEASURED`, from the closed loop's state and outputs). Each signal is sampled on its own
grid (its period rounded to whole controller samples), gets white noise and a constant bias
drawn once per run, is quantised to its resolution, and reaches the ECU ``ceil(latency /
sample_time)`` samples after it was taken. All randomness comes from one
``numpy.random.Generator`` seeded by the run's seed, drawn in a fixed order, so a seed gives the
same measurements every time and another seed different ones.
"""

from __future__ import annotations

import math

import numpy as np

from models.layout import WHEEL_LABELS
from models.parameters import SensorSet, SensorSpec
from workbench.sim.closed_loop import OUTPUTS, Sim

WHEEL_SPEED_NAMES = tuple(f"omega_{w}" for w in WHEEL_LABELS)
# the measured signals, in order; a column <name>_meas of every time series
MEASURED = ("a_x", "a_y", "r", *WHEEL_SPEED_NAMES, "delta", "omega_m", "M_m", "V_batt", "I_batt")
# where each signal's truth is: the simulation state (Sim) or the closed loop's outputs. The
# accelerometers measure the IMU's specific force f_x, f_y (models.vehicle.imu_specific_force).
_TRUTH = {"a_x": "f_x", "a_y": "f_y", "omega_m": "omega_m", "M_m": "M_m", "V_batt": "V_batt"}
_TRUTH |= {"I_batt": "I_batt"}
_OUT = {name: i for i, name in enumerate(OUTPUTS)}


def _spec(sensors: SensorSet, name: str) -> SensorSpec:
    return sensors.omega if name in WHEEL_SPEED_NAMES else getattr(sensors, name)


def delay_samples(spec: SensorSpec, sample_time: float) -> int:
    """Controller samples from a measurement to the first sample that can use it."""
    return math.ceil(spec.latency_s / sample_time - 1e-9)


# where each MEASURED signal's truth is: in the outputs or in the state (each index 0 where
# the signal is in the other)
_FROM_OUT = np.array([n in _TRUTH for n in MEASURED])
_OUT_INDEX = np.array([_OUT[_TRUTH[n]] if n in _TRUTH else 0 for n in MEASURED])
_STATE_INDEX = np.array([0 if n in _TRUTH else Sim[n] for n in MEASURED])


def true_signals(s: np.ndarray, out: np.ndarray) -> np.ndarray:
    """The true value of every :data:`MEASURED` signal from the simulation state and outputs."""
    return np.where(_FROM_OUT, out[_OUT_INDEX], s[_STATE_INDEX])


class Sensors:
    """One run's measurements of :data:`MEASURED`, from ``measure(k, truth)`` at each sample."""

    def __init__(self, sensors: SensorSet, sample_time: float, samples: int, seed: int) -> None:
        specs = [_spec(sensors, n) for n in MEASURED]
        self.period = np.array([max(1, round(1.0 / (sp.rate_hz * sample_time))) for sp in specs])
        self.delay = np.array([delay_samples(sp, sample_time) for sp in specs])
        self.noise = np.array([sp.noise for sp in specs])
        self.resolution = np.array([sp.resolution for sp in specs])
        rng = np.random.default_rng(seed)
        self.bias = rng.standard_normal(len(specs)) * np.array([sp.bias for sp in specs])
        # every sample's noise drawn at once: the generator fills in order, so these are the
        # draws one call per sample would make
        self.draws = self.noise * rng.standard_normal((samples + 1, len(specs)))
        self.quantised = self.resolution > 0
        self.step = np.where(self.quantised, self.resolution, 1.0)
        self.values = np.full((samples + 1, len(specs)), np.nan)

    def measure(self, k: int, truth: np.ndarray) -> None:
        """Take the measurements of sample ``k`` from the true signals (every signal draws its
        noise at every sample, on its grid or not, so the draws do not depend on the rates)."""
        y = truth + self.bias + self.draws[k]
        self.values[k] = np.where(self.quantised, np.round(y / self.step) * self.step, y)

    def taken(self, m: int) -> np.ndarray:
        """Which signals took a measurement at sample ``m`` (their grid), as 0/1."""
        return ((m >= 0) & (m % self.period == 0)).astype(float)

    def at(self, m: int) -> np.ndarray:
        """The measurements taken at sample ``m`` (NaN where none: off its grid or m < 0)."""
        if m < 0:
            return np.full(len(MEASURED), np.nan)
        return np.where(self.taken(m) > 0, self.values[m], np.nan)

    def latest(self, k: int) -> np.ndarray:
        """What the ECU holds at sample ``k``: each signal's newest measurement that has
        arrived (before the first arrival, the first measurement: the car was running steadily
        before t = 0)."""
        m = np.maximum((k - self.delay) // self.period * self.period, 0)
        return self.values[m, np.arange(len(MEASURED))]
