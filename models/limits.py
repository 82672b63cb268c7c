"""Physical limits every user of the model shares: the plant's closed loop, the controllers and
the analyses take them from here. Floats or CasADi expressions alike; units SI unless a name
says otherwise."""

from __future__ import annotations

import casadi as ca

KN = 1000.0  # N (m) per kN (m): the unit the optimisation problems scale torques and forces by


def motor_torque_limit(omega, map_limit, charge_power_limit):
    """The motor's braking torque bound at the wheels [N m]: its speed-dependent map's
    ``map_limit`` and, conservatively (efficiency < 1), mechanical power within the battery's
    charge-power limit [W] at the front wheels' speed ``omega`` [rad/s] (at least 1 rad/s)."""
    return ca.fmin(map_limit, charge_power_limit / ca.fmax(omega, 1.0))


def friction_torque_capacity(R: float, mu, Fz, Fy):
    """The braking torque [N m] a wheel of radius ``R`` can still take beside its lateral force
    ``Fy`` inside the friction circle mu Fz (0 where Fy alone uses it up)."""
    return R * ca.sqrt(ca.fmax((mu * Fz) ** 2 - Fy**2, 0.0))
