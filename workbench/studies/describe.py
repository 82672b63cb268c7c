"""``workbench describe``: the handling and powertrain figures of a parameter set.

Every figure is computed from the shared model's Functions (tyre slope by CasADi derivative,
steady states by Newton on the full 8-DOF plant), not from the parameter file's numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from models.build import CarModel
from models.layout import WHEEL_LABELS
from models.steady_state import SteadyStateSolver, linear_bicycle

KMH_100 = 100.0 / 3.6
# docs/modelling.md: the paper's steering gives a steady lateral acceleration of about 0.6 mu g
PAPER_LATERAL_FRACTION = 0.6
# below this |K_us| u^2 / L at 100 km/h the car is neutral steer to rounding
NEUTRAL_TOLERANCE = 1e-9


@dataclass
class Figure:
    """One printed line: a quantity, its value(s) and unit, and how it was obtained."""

    name: str
    value: Any
    unit: str
    note: str = ""


@dataclass
class Description:
    """All figures of ``describe``, grouped by section, ready for a table or JSON."""

    mu: float
    sections: dict[str, list[Figure]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """The figures as JSON-ready nested dicts, section by section."""
        return {
            "mu": self.mu,
            **{
                section: {f.name: {"value": f.value, "unit": f.unit, "note": f.note} for f in figs}
                for section, figs in self.sections.items()
            },
        }


def _wheels(values: np.ndarray) -> dict[str, float]:
    return {label: round(float(v), 3) for label, v in zip(WHEEL_LABELS, values, strict=True)}


def describe(car: CarModel, mu: float) -> Description:
    """Compute the figures for ``car`` on a road of friction ``mu``."""
    solver = SteadyStateSolver(car.vehicle, car.plant)
    out = Description(mu=mu)
    out.sections["handling"] = _handling(car, mu, solver)
    out.sections["powertrain"] = _powertrain(car)
    out.sections["paper manoeuvre at 100 km/h"] = _manoeuvre(car, mu, solver)
    return out


def _handling(car: CarModel, mu: float, solver: SteadyStateSolver) -> list[Figure]:
    """The car's handling: wheel loads, cornering stiffnesses, understeer and its speed, the
    yaw-rate gain of the linear bicycle beside the 8-DOF model's."""
    vehicle, p = car.vehicle, car.params.vehicle
    bicycle = linear_bicycle(vehicle, mu)
    neutral = abs(bicycle.K_us) * KMH_100**2 / p.L < NEUTRAL_TOLERANCE
    if neutral:
        speed_fig = Figure(
            "characteristic / critical speed",
            None,
            "km/h",
            "none: neutral steer (cornering stiffness proportional to the static axle loads)",
        )
    elif bicycle.K_us > 0:
        speed_fig = Figure(
            "characteristic speed", float(np.sqrt(p.L / bicycle.K_us) * 3.6), "km/h", "understeer"
        )
    else:
        speed_fig = Figure(
            "critical speed", float(np.sqrt(-p.L / bicycle.K_us) * 3.6), "km/h", "oversteer"
        )
    small_delta = 1e-3
    nonlinear_gain = solver.at_steer(KMH_100, small_delta, mu).x[2] / small_delta
    linear_gain = bicycle.yaw_rate_gain(KMH_100)
    return [
        Figure("static wheel loads", _wheels(vehicle.Fz_static), "N"),
        Figure("front axle cornering stiffness", round(bicycle.C_front, 1), "N/rad"),
        Figure("rear axle cornering stiffness", round(bicycle.C_rear, 1), "N/rad"),
        Figure(
            "understeer gradient K_us",
            float(bicycle.K_us),
            "rad s^2/m",
            f"{np.degrees(bicycle.K_us) * p.g:.3g} deg/g",
        ),
        speed_fig,
        Figure("yaw-rate gain r/delta at 100 km/h, linear bicycle", round(linear_gain, 4), "1/s"),
        Figure(
            "yaw-rate gain r/delta at 100 km/h, 8-DOF model",
            round(float(nonlinear_gain), 4),
            "1/s",
            f"steady state at delta = {small_delta} rad; "
            f"{100 * (nonlinear_gain / linear_gain - 1):+.2f} % vs bicycle",
        ),
    ]


def _powertrain(car: CarModel) -> list[Figure]:
    """The powertrain at 100 km/h: the motor's speed, its regenerative torque and power, the
    battery and its charge-power limit."""
    R = car.params.vehicle.R
    omega_wheel = KMH_100 / R
    M_rb_max = float(car.powertrain.regen_limit(omega_wheel))
    P_elec = float(car.powertrain.motor_power(M_rb_max, omega_wheel))
    battery = car.params.battery
    P_charge = float(car.powertrain.battery(0.0, battery.soc_initial)[3])
    motor_rpm = car.params.motor.gear_ratio * omega_wheel * 30 / np.pi
    return [
        Figure("motor speed at 100 km/h", round(motor_rpm, 1), "rpm"),
        Figure("max regen torque at the wheels, 100 km/h", round(M_rb_max, 1), "N m"),
        Figure("max regen force at the wheels, 100 km/h", round(M_rb_max / R, 1), "N"),
        Figure("electrical power at that torque", round(P_elec / 1e3, 2), "kW"),
        Figure(
            "battery pack",
            f"{battery.modules_in_series} modules x{battery.capacity_scale:g}, "
            f"{battery.capacity_Ah:.1f} Ah, {battery.nominal_energy_kWh:.1f} kWh",
            "",
        ),
        Figure(
            f"battery charge-power limit at SoC {battery.soc_initial}",
            round(P_charge / 1e3, 1),
            "kW",
        ),
    ]


def _manoeuvre(car: CarModel, mu: float, solver: SteadyStateSolver) -> list[Figure]:
    """The paper's turn at 100 km/h: its steady state, wheel loads and each axle's braking
    force available while it holds its side force."""
    vehicle, p = car.vehicle, car.params.vehicle
    a_y = PAPER_LATERAL_FRACTION * mu * p.g
    steady = solver.at_lateral_acceleration(KMH_100, a_y, mu)
    sig = car.plant.signals(steady.x, np.r_[0, 0, 0, 0, -steady.drive_torque], steady.delta, mu)
    Fy, Fz = (np.asarray(v).ravel() for v in (sig[1], sig[2]))
    manoeuvre = [
        Figure(
            "steady lateral acceleration", round(a_y, 4), "m/s^2", f"{PAPER_LATERAL_FRACTION} mu g"
        ),
        Figure("steer angle delta_0 (8-DOF steady state)", round(steady.delta, 6), "rad"),
        Figure("wheel loads in the turn", _wheels(Fz), "N"),
    ]
    for name, wheels in (("front", slice(0, 2)), ("rear", slice(2, 4))):
        Fy_axle, Fz_axle = float(Fy[wheels].sum()), float(Fz[wheels].sum())
        capacity = vehicle.tyre.braking_capacity(Fy_axle, Fz_axle, mu)
        ellipse = float(np.sqrt(max((mu * Fz_axle) ** 2 - Fy_axle**2, 0.0)))
        manoeuvre.append(
            Figure(
                f"{name} axle: braking force available",
                round(capacity, 1),
                "N",
                f"combined-slip MF while holding F_y = {Fy_axle:.0f} N; "
                f"friction ellipse would give {ellipse:.0f} N",
            )
        )
    return manoeuvre
