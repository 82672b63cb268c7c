"""The continuous algebraic Riccati equation A^T P + P A - P B R^-1 B^T P + Q = 0 (paper eq 34).

:func:`kleinman` is the paper's solver: Newton-Kleinman iteration (each step one Lyapunov
equation, SciPy's Bartels-Stewart) with a maximum number of iterations, warm-started from the
previous sample's P. :func:`care_reference` is the reference path (python-control's ``care``,
SLICOT when slycot is installed) for tests and benchmarks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_are, solve_continuous_lyapunov


@dataclass(frozen=True)
class RiccatiSolution:
    P: np.ndarray
    iterations: int
    residual: float  # relative: ||ARE(P)||_F / (||A^T P||_F + ||P B R^-1 B^T P||_F + ||Q||_F)
    restarted: bool  # the warm start was not stabilising: a direct CARE solve was used


def are_residual(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, P: np.ndarray
) -> float:
    """Relative Frobenius residual of the ARE at P."""
    AtP = A.T @ P
    PBRBP = P @ B @ np.linalg.solve(R, B.T @ P)
    res = AtP + AtP.T - PBRBP + Q
    scale = 2 * np.linalg.norm(AtP) + np.linalg.norm(PBRBP) + np.linalg.norm(Q)
    return float(np.linalg.norm(res) / scale) if scale > 0 else 0.0


def is_hurwitz(M: np.ndarray) -> bool:
    return bool(np.max(np.linalg.eigvals(M).real) < 0.0)


def kleinman(
    A: np.ndarray,
    B: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    P0: np.ndarray | None,
    max_iter: int,
    tol: float = 1e-12,
) -> RiccatiSolution:
    """Newton-Kleinman from P0 (its gain must stabilise A - B K; else one direct solve)."""
    restarted = False
    if P0 is None or not is_hurwitz(A - B @ np.linalg.solve(R, B.T @ P0)):
        P0 = solve_continuous_are(A, B, Q, R)
        restarted = True
    P = P0
    iterations = 0
    for iterations in range(1, max_iter + 1):  # noqa: B007
        K = np.linalg.solve(R, B.T @ P)
        Ac = A - B @ K
        P_next = solve_continuous_lyapunov(Ac.T, -(Q + K.T @ R @ K))
        P_next = 0.5 * (P_next + P_next.T)
        change = np.linalg.norm(P_next - P) / max(np.linalg.norm(P_next), 1e-300)
        P = P_next
        if change < tol:
            break
    return RiccatiSolution(P, iterations, are_residual(A, B, Q, R, P), restarted)


def care_reference(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """P from python-control's ``care`` (SLICOT SB02MD through slycot when installed)."""
    import control

    P, _, _ = control.care(A, B, Q, R)
    return np.asarray(P)


def solve_are(
    method: str,
    A: np.ndarray,
    B: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    P0: np.ndarray | None,
    max_iter: int,
    tol: float,
) -> RiccatiSolution:
    """The ARE by ``method``: ``kleinman`` (the paper's), ``scipy`` or ``care`` (references)."""
    if method == "kleinman":
        return kleinman(A, B, Q, R, P0, max_iter, tol)
    P = solve_continuous_are(A, B, Q, R) if method == "scipy" else care_reference(A, B, Q, R)
    return RiccatiSolution(P, 1, are_residual(A, B, Q, R, P), False)
