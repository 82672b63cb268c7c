"""Fixed-step explicit integration of the model's Functions, batched into one CasADi call."""

from __future__ import annotations

import casadi as ca


def rk4_step(dynamics: ca.Function, h: float, substeps: int = 1) -> ca.Function:
    """x(t + substeps h) from x(t) by ``substeps`` classical RK4 steps of ``h`` seconds.

    ``dynamics`` maps (x, *params) -> dx; the returned Function has the same arguments, with the
    parameters (inputs, steer, friction) held over the interval (zero-order hold). The steps are
    unrolled in SX, so one Python call integrates the whole interval.
    """
    x = ca.SX.sym("x", dynamics.size1_in(0))
    params = [
        ca.SX.sym(dynamics.name_in(i), dynamics.sparsity_in(i)) for i in range(1, dynamics.n_in())
    ]
    xk = x
    for _ in range(substeps):
        k1 = dynamics(xk, *params)
        k2 = dynamics(xk + 0.5 * h * k1, *params)
        k3 = dynamics(xk + 0.5 * h * k2, *params)
        k4 = dynamics(xk + h * k3, *params)
        xk = xk + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(
        f"{dynamics.name()}_rk4",
        [x, *params],
        [xk],
        [dynamics.name_in(0), *(dynamics.name_in(i) for i in range(1, dynamics.n_in()))],
        ["x_next"],
    )
