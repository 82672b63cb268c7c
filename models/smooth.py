"""Smooth building blocks that work on CasADi SX/MX/DM and generate to plain C (libm only).

The models avoid branches on signs. Where a ratio is 0/0 at the origin, the limit is used inside
a band ``|s| < RATIO_BAND`` through a Taylor expansion that matches the exact ratio to rounding.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeAlias

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

# A CasADi SX, MX or DM expression or a float. CasADi's type stubs do not type arithmetic that
# mixes them (SX * float is fine at run time, a checker rejects SX | MX operands), so the
# checker sees Any; the annotation still tells the reader what goes in.
Expr: TypeAlias = Any

RATIO_BAND = 1e-6


def smooth_abs(x: Expr, eps: float) -> Expr:
    """sqrt(x^2 + eps^2): |x| with a rounded corner of width eps."""
    return ca.sqrt(x * x + eps * eps)


def smooth_positive(x: Expr, eps: float) -> Expr:
    """(x + sqrt(x^2 + eps^2)) / 2: max(x, 0), rounded; error eps^2/(4x) for x >> eps."""
    return 0.5 * (x + ca.sqrt(x * x + eps * eps))


def ratio_with_limit(numerator: Expr, s: Expr, series: Expr) -> Expr:
    """numerator / s for |s| >= RATIO_BAND, else ``series`` (its expansion about s = 0)."""
    small = ca.fabs(s) < RATIO_BAND
    safe = ca.if_else(small, RATIO_BAND, s)
    return ca.if_else(small, series, numerator / safe)


class CubicSplineBasis:
    """Not-a-knot cubic spline basis on a grid, in truncated-power form.

    phi(x) = [1, t, t^2, t^3, (t - tau_k)_+^3 ...], t the grid-normalised coordinate clamped to
    [0, 1] (no extrapolation), tau_k the interior grid points but the second and second-last.
    The basis spans exactly the C^2 cubic splines that interpolate with not-a-knot ends, and it
    evaluates with ``fmax`` only, so it is valid SX and generates to plain C.
    """

    def __init__(self, grid: ArrayLike) -> None:
        points = np.asarray(grid, dtype=float)
        if points.ndim != 1 or points.size < 4 or np.any(np.diff(points) <= 0):
            raise ValueError("a spline grid needs at least 4 strictly ascending points")
        self.lo = float(points[0])
        self.span = float(points[-1] - points[0])
        self.knots: np.ndarray = (points[2:-2] - self.lo) / self.span
        self.size = points.size
        self.collocation = np.array([self.numeric(x) for x in points])

    def _t(self, x: Expr) -> Expr:
        return ca.fmin(ca.fmax((x - self.lo) / self.span, 0.0), 1.0)

    def __call__(self, x: Expr) -> list[Expr]:
        t = self._t(x)
        return [1.0, t, t * t, t * t * t] + [ca.fmax(t - k, 0.0) ** 3 for k in self.knots]

    def numeric(self, x: float) -> np.ndarray:
        """The basis at a number ``x`` (numpy), as used to fit the coefficients."""
        return np.array([float(v) for v in self(ca.DM(x))])


def spline_1d(grid: ArrayLike, values: ArrayLike) -> Callable[[Expr], Expr]:
    """Interpolating C^2 cubic spline y(x) through (grid, values), as an expression builder."""
    basis = CubicSplineBasis(grid)
    coef = np.linalg.solve(basis.collocation, np.asarray(values, dtype=float))

    def evaluate(x: Expr) -> Expr:
        return sum(c * b for c, b in zip(coef, basis(x), strict=True))

    return evaluate


def spline_2d(
    grid_x: ArrayLike, grid_y: ArrayLike, values: np.ndarray
) -> Callable[[Expr, Expr], Expr]:
    """Interpolating tensor-product C^2 cubic spline z(x, y) through values[i, j] at the grids."""
    bx, by = CubicSplineBasis(grid_x), CubicSplineBasis(grid_y)
    values = np.asarray(values, dtype=float)
    if values.shape != (bx.size, by.size):
        raise ValueError(f"values must have shape {(bx.size, by.size)}, got {values.shape}")
    # Phi_x G Phi_y^T = Z  ->  G = Phi_x^-1 Z Phi_y^-T
    coef = np.linalg.solve(by.collocation, np.linalg.solve(bx.collocation, values).T).T

    def evaluate(x: Expr, y: Expr) -> Expr:
        px, py = bx(x), by(y)
        return sum(coef[i, j] * px[i] * py[j] for i in range(bx.size) for j in range(by.size))

    return evaluate
