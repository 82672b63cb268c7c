"""Front-axle motor/generator (ADVISOR MC_PM49) and battery pack (ADVISOR ESS_LI7_temp).

Sign conventions: ``M_rb`` >= 0 is the regenerative braking torque at the wheels (both front
wheels together, N m); the motor speed is the gear ratio times the mean front wheel speed.
Battery power ``P`` > 0 charges the pack (W); current ``I`` > 0 charges it (A).

The maps are smooth so that they live in SX and generate to plain C:

- max generating torque: ``T_max / (1 + (omega/omega_b)^n)^(1/n) * tanh((omega/omega_fade)^2)``,
  a smooth minimum of the map's constant-torque and constant-power parts, faded to 0 at standstill;
- efficiency: the C^2 tensor-product cubic spline through the generating half of the ADVISOR
  map, held constant outside the grid (:func:`models.smooth.spline_2d`, truncated-power form:
  ``fmax`` only, no lookup tables, because CasADi's ``interpolant`` does not expand to SX);
- battery open-circuit voltage and resistances: C^2 cubic splines in SoC.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from models.parameters import BatteryParams, ModelParams, MotorParams
from models.smooth import Expr, spline_1d, spline_2d


class Motor:
    """MC_PM49 in generating mode, seen from the wheels through a fixed gear."""

    def __init__(self, p: MotorParams) -> None:
        self.p = p
        self.torque_limit = float(p.max_gen_torque.max())
        self.power_limit = float(np.max(p.max_gen_torque * p.speed))
        self.omega_base = self.power_limit / self.torque_limit
        # ADVISOR's omega = 0 row and T = 0 column are copies of their neighbours (data header);
        # fitting without them and holding the spline constant below the first real point
        # reproduces them exactly and avoids the spline's ringing across the duplicated cell.
        self._efficiency = spline_2d(p.speed[1:], p.gen_torque[1:], p.efficiency[1:, 1:])

    def max_gen_torque(self, omega_m: Expr) -> Expr:
        """Largest generating torque at the shaft [N m] at motor speed ``omega_m`` [rad/s]."""
        n = self.p.corner_sharpness
        ratio_sq = (omega_m / self.omega_base) ** 2
        corner = (1.0 + ratio_sq ** (0.5 * n)) ** (-1.0 / n)
        fade = ca.tanh((omega_m / self.p.omega_fade) ** 2)
        return self.torque_limit * corner * fade

    def efficiency(self, omega_m: Expr, torque: Expr) -> Expr:
        """Electrical out / mechanical in at shaft speed [rad/s] and generating torque [N m]."""
        return self._efficiency(omega_m, torque)

    def speed(self, omega_front_mean: Expr) -> Expr:
        """Motor speed [rad/s] from the mean front wheel speed [rad/s]."""
        return self.p.gear_ratio * omega_front_mean

    def max_regen_torque(self, omega_front_mean: Expr) -> Expr:
        """Largest regenerative torque at the wheels, M_rb [N m]."""
        return self.p.gear_ratio * self.max_gen_torque(self.speed(omega_front_mean))

    def electrical_power(self, M_rb: Expr, omega_front_mean: Expr) -> Expr:
        """Electrical power delivered to the battery terminals [W] for wheel torque M_rb."""
        omega_m = self.speed(omega_front_mean)
        torque = M_rb / self.p.gear_ratio
        return self.efficiency(omega_m, torque) * torque * omega_m


class Battery:
    """Rint pack: terminal power -> current -> SoC rate, with its charge-power limit."""

    def __init__(self, p: BatteryParams) -> None:
        self.p = p
        self.voc = spline_1d(p.soc, p.voc)
        self.r_chg = spline_1d(p.soc, p.r_chg)
        self.r_dis = spline_1d(p.soc, p.r_dis)

    def _charging(self, P: Expr) -> Expr:
        return 0.5 * (1.0 + ca.tanh(P / self.p.P_eps))

    def resistance(self, P: Expr, soc: Expr) -> Expr:
        """Internal resistance [ohm]: charge resistance when charging, blended smoothly."""
        w = self._charging(P)
        return w * self.r_chg(soc) + (1.0 - w) * self.r_dis(soc)

    def current(self, P: Expr, soc: Expr) -> Expr:
        """Current [A] at terminal power P [W]: P = (U_oc + R I) I solved for I."""
        voc = self.voc(soc)
        disc = ca.fmax(voc * voc + 4.0 * self.resistance(P, soc) * P, 0.0)
        return 2.0 * P / (voc + ca.sqrt(disc))

    def soc_rate(self, P: Expr, soc: Expr) -> Expr:
        """dSoC/dt [1/s]; the coulombic efficiency applies to charging current."""
        eta = 1.0 - (1.0 - self.p.coulombic_eff) * self._charging(P)
        return eta * self.current(P, soc) / (3600.0 * self.p.capacity_Ah)

    def stored_power(self, P: Expr, soc: Expr) -> Expr:
        """Power into the cells after the resistance loss, U_oc I [W]."""
        return self.voc(soc) * self.current(P, soc)

    def terminal_voltage(self, P: Expr, soc: Expr) -> Expr:
        """Terminal voltage [V] at terminal power P [W] (> 0 charging): U_oc + R I."""
        return self.voc(soc) + self.resistance(P, soc) * self.current(P, soc)

    def max_charge_power(self, soc: Expr) -> Expr:
        """Terminal power [W] at which the terminal voltage reaches the pack's v_max."""
        return self.p.v_max * (self.p.v_max - self.voc(soc)) / self.r_chg(soc)


@dataclass(frozen=True)
class PowertrainFunctions:
    """CasADi Functions of motor and battery (SX)."""

    regen_limit: ca.Function  # (omega_front_mean) -> M_rb_max [N m at the wheels]
    motor_power: ca.Function  # (M_rb, omega_front_mean) -> P_elec [W]
    efficiency: ca.Function  # (omega_m, T_m) -> eta [-]
    # (P, soc) -> I [A], dsoc [1/s], P_stored [W], P_charge_max [W], terminal voltage V [V]
    battery: ca.Function


def powertrain_functions(params: ModelParams) -> PowertrainFunctions:
    """Build the motor and battery Functions once per parameter set."""
    motor, battery = Motor(params.motor), Battery(params.battery)
    omega, M_rb, T_m, P, soc = (ca.SX.sym(n) for n in ("omega", "M_rb", "T_m", "P", "soc"))
    return PowertrainFunctions(
        regen_limit=ca.Function(
            "regen_limit", [omega], [motor.max_regen_torque(omega)], ["omega"], ["M_rb_max"]
        ),
        motor_power=ca.Function(
            "motor_power",
            [M_rb, omega],
            [motor.electrical_power(M_rb, omega)],
            ["M_rb", "omega"],
            ["P_elec"],
        ),
        efficiency=ca.Function(
            "motor_efficiency",
            [omega, T_m],
            [motor.efficiency(omega, T_m)],
            ["omega_m", "T_m"],
            ["eta"],
        ),
        battery=ca.Function(
            "battery",
            [P, soc],
            [
                battery.current(P, soc),
                battery.soc_rate(P, soc),
                battery.stored_power(P, soc),
                battery.max_charge_power(soc),
                battery.terminal_voltage(P, soc),
            ],
            ["P", "soc"],
            ["I", "dsoc", "P_stored", "P_charge_max", "V"],
        ),
    )
