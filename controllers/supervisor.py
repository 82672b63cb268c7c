"""The supervisor of the paper's Figure 5: the references and limits handed to the controller.

It runs on the ECU, so it works from what the car knows: the speed and steer angle (true, or
measured and estimated), the friction the car believes, and the battery's state of charge
(ASSUMED known to the battery management system: over a braking run of seconds the SoC moves
by well under 1 %, and the charge-power limit with it). Its model is the controller's own
(:class:`~models.build.CarModel`, possibly with mismatched parameters).
"""

from __future__ import annotations

import casadi as ca

from controllers.base import Reference
from models.build import CarModel
from models.compiled import Native
from models.steady_state import reference_model


class Supervisor:
    """``reference(...)``: r_des and beta_ref of the reference model (bicycle yaw rate bounded
    by 0.85 mu g / u_f, its steady side slip) and the battery's charge-power limit [W]."""

    def __init__(self, car: CarModel) -> None:
        u_f, delta, mu, soc = (ca.SX.sym(n) for n in ("u_f", "delta", "mu", "soc"))
        r_des, beta_ref = reference_model(car.vehicle, u_f, delta, mu)
        charge_limit = car.powertrain.battery(0.0, soc)[3]  # depends on the SoC only
        self._signals = Native(
            ca.Function(
                "supervisor",
                [u_f, delta, mu, soc],
                [ca.vertcat(r_des, beta_ref, charge_limit)],
                ["u_f", "delta", "mu", "soc"],
                ["signals"],
            )
        )

    def reference(
        self,
        t: float,
        delta: float,
        decel_cmd: float,
        u_f: float,
        mu: float,
        soc: float,
        abs_active: tuple[bool, bool, bool, bool] = (False, False, False, False),
        wheel_speeds: tuple[float, float, float, float] | None = None,
    ) -> Reference:
        """The controller's :class:`Reference` at time ``t`` [s] from the known forward speed
        ``u_f`` [m/s], steer ``delta`` [rad], friction ``mu`` and SoC, for the driver's
        deceleration demand ``decel_cmd`` [m/s^2], with the brake ECU's ABS flags and the wheel
        speeds the car knows [rad/s], passed on."""
        r_des, beta_ref, limit = self._signals(u_f, delta, mu, soc)[0]
        return Reference(t, delta, decel_cmd, float(r_des), float(beta_ref), float(limit), mu=mu,
                         abs_active=abs_active, wheel_speeds=wheel_speeds)  # fmt: skip
