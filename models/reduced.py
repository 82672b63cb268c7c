"""The controllers' reduced model: z = [u_f, v, r, phi, dphi] with quasi-static wheels (Appendix 1).

Built from the same :class:`~models.vehicle.VehicleModel` expressions as the plant. "Quasi-static"
means each wheel decelerates with the car, ``d(omega_i)/dt = (du_f/dt) / R``, so eqs (5)-(8)
give its longitudinal force from its braking torque::

    F_x,i = -(M_br,i + I_w (du_f/dt) / R) / R

and its slip ``kappa_i`` is the one at which the combined-slip tyre delivers that force at the
current slip angle and load (docs/modelling.md, "How the SDRE senses tyre saturation"). The slip is
found by a fixed number of projected Newton steps on each wheel (loads and du_f/dt updated every
step), kept within the pure-slip peak slips: a torque the tyre cannot carry leaves the wheel at its
peak force (the quasi-static picture ends where a real wheel would lock). Valid away from
standstill.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from models.layout import Input, Reduced
from models.smooth import Expr
from models.vehicle import VehicleModel

NEWTON_STEPS = 10


def quasi_static_slips(
    model: VehicleModel,
    z: ca.SX,
    u: ca.SX,
    delta: Expr,
    mu: Expr,
    steps: int = NEWTON_STEPS,
    kappa0: ca.SX | None = None,
) -> ca.SX:
    """Wheel slips [4] at which the tyres carry the torques ``u`` quasi-statically: ``steps``
    projected Newton steps from ``kappa0`` (e.g. the previous sample's slips) or, by default,
    from the linear tyre's slip at the static loads."""
    p = model.p
    M_br = model.wheel_torques(u)
    kappa_peak, _ = model.tyre.peak_slips(mu)
    K_x = model.tyre.lon.K_per_Fz
    start = -M_br / (p.R * K_x * model.Fz_static) if kappa0 is None else kappa0
    kappa = ca.fmax(ca.fmin(start, kappa_peak), -kappa_peak)
    for _ in range(steps):
        forces = model.tyre_forces(z, kappa, delta, mu)
        du = model.chassis_accelerations(z, forces)[0]
        target = -(M_br + p.I_w * du / p.R) / p.R
        slope = ca.fmax(forces.dFx_dkappa, 1e-3 * K_x * forces.Fz)
        kappa = kappa + (target - forces.Fx) / slope
        kappa = ca.fmax(ca.fmin(kappa, kappa_peak), -kappa_peak)
    return kappa


@dataclass(frozen=True)
class ReducedFunctions:
    """CasADi Functions of the reduced model."""

    from_slips: ca.Function  # (z[5], kappa[4], delta, mu) -> dz[5]
    slips: ca.Function  # (z[5], u[5], delta, mu) -> kappa[4]
    dynamics: ca.Function  # (z[5], u[5], delta, mu) -> dz[5]


def reduced_functions(model: VehicleModel) -> ReducedFunctions:
    """Build the reduced model's Functions (SX) once per parameter set."""
    z = ca.SX.sym("z", Reduced.size())
    u = ca.SX.sym("u", Input.size())
    kappa = ca.SX.sym("kappa", 4)
    delta, mu = ca.SX.sym("delta"), ca.SX.sym("mu")
    from_slips = ca.Function(
        "reduced_from_slips",
        [z, kappa, delta, mu],
        [model.body_derivative(z, model.tyre_forces(z, kappa, delta, mu))],
        ["z", "kappa", "delta", "mu"],
        ["dz"],
    )
    kappa_qs = quasi_static_slips(model, z, u, delta, mu)
    slips = ca.Function(
        "quasi_static_slips", [z, u, delta, mu], [kappa_qs], ["z", "u", "delta", "mu"], ["kappa"]
    )
    dynamics = ca.Function(
        "reduced_dynamics",
        [z, u, delta, mu],
        [from_slips(z, slips(z, u, delta, mu), delta, mu)],
        ["z", "u", "delta", "mu"],
        ["dz"],
    )
    return ReducedFunctions(from_slips=from_slips, slips=slips, dynamics=dynamics)
