"""Fixed-step explicit integration of the model's Functions, batched into one CasADi call."""

from __future__ import annotations

import casadi as ca


def _held_arguments(dynamics: ca.Function) -> tuple[ca.SX, list[ca.SX]]:
    """The state and the parameters (held over the interval) of ``dynamics``, as symbols."""
    x = ca.SX.sym("x", dynamics.size1_in(0))
    params = [
        ca.SX.sym(dynamics.name_in(i), dynamics.sparsity_in(i)) for i in range(1, dynamics.n_in())
    ]
    return x, params


def _interval(
    dynamics: ca.Function, suffix: str, x: ca.SX, params: list[ca.SX], x_end: ca.SX
) -> ca.Function:
    """The interval x -> ``x_end`` as a Function with ``dynamics``' argument names."""
    return ca.Function(
        f"{dynamics.name()}_{suffix}",
        [x, *params],
        [x_end],
        [dynamics.name_in(0), *(dynamics.name_in(i) for i in range(1, dynamics.n_in()))],
        ["x_next"],
    )


def rk4_step(dynamics: ca.Function, h: float, substeps: int = 1) -> ca.Function:
    """x(t + substeps h) from x(t) by ``substeps`` classical RK4 steps of ``h`` seconds.

    ``dynamics`` maps (x, *params) -> dx; the returned Function has the same arguments, with the
    parameters (inputs, steer, friction) held over the interval (zero-order hold). The steps are
    unrolled in SX, so one Python call integrates the whole interval.
    """
    x, params = _held_arguments(dynamics)
    xk = x
    for _ in range(substeps):
        k1 = dynamics(xk, *params)
        k2 = dynamics(xk + 0.5 * h * k1, *params)
        k3 = dynamics(xk + 0.5 * h * k2, *params)
        k4 = dynamics(xk + h * k3, *params)
        xk = xk + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return _interval(dynamics, "rk4", x, params, xk)


def semi_implicit_step(
    dynamics: ca.Function, stiff: slice, h: float, substeps: int = 1
) -> ca.Function:
    """x(t + substeps h) from x(t) by ``substeps`` semi-implicit Euler steps of ``h`` seconds.

    For stiff states whose own feedback is fast but weakly coupled, such as the wheel speeds
    (a wheel's slip settles in about 4 ms at 100 km/h and 1 ms at 10 m/s; the body's modes take
    tenths of a second): the entries ``stiff`` take a linearly implicit step in their own
    diagonal Jacobian, x_i+ = x_i + h f_i / (1 - h min(df_i/dx_i, 0)); the others an explicit
    Euler step. Only the stabilising part of the diagonal is taken implicitly, so the divisor
    is >= 1 everywhere: well posed where a wheel is on the falling side of its tyre curve
    (df_i/dx_i > 0, the wheel locking), where the fully implicit step would be singular at
    h df_i/dx_i = 1. L-stable in the stiff entries: a transient far faster than h is damped to
    its quasi-steady value within one step, not amplified. ``dynamics``: (x, *params) -> dx,
    parameters held over the interval as in :func:`rk4_step`.
    """
    x, params = _held_arguments(dynamics)
    dx = dynamics(x, *params)
    own = ca.diag(ca.jacobian(dx[stiff], x[stiff]))
    rates = ca.Function("rates", [x, *params], [dx, own])
    xk = x
    for _ in range(substeps):
        f, slope = rates(xk, *params)
        divisor = ca.SX.ones(x.numel())
        divisor[stiff] = 1.0 - h * ca.fmin(slope, 0.0)
        xk = xk + h * f / divisor
    return _interval(dynamics, "semi_implicit", x, params, xk)
