"""Brake allocation: five torques that deliver a longitudinal force and a yaw moment, motor first.

Variables x = [M_fr1r, M_fr1l, M_fr2r, M_fr2l, M_rb] in kN m (for conditioning). With
quasi-static wheels the braking force is F = a'x = sum(x) / R [kN] and the direct yaw moment of
left/right differences M_z = m'x = (l/R)(x_1l - x_1r + x_2l - x_2r) [kN m]; the motor, split
equally, adds none. Bounds: x >= 0, M_rb <= the motor's limit, and each wheel's total braking
torque within what its friction ellipse leaves beside its lateral force (linear rows).

Two QPs, solved in turn (a lexicographic least-squares allocation):

1. tracking: min w_F (a'x - F_dem)^2 + w_M (m'x - M_dem)^2 + eps_t |x|^2 within the bounds, so
   an infeasible demand degrades to its weighted least-squares best, d* = (a'x*, m'x*);
2. regeneration: min (friction torque) + eps_s |friction torques|^2 subject to a'x = F*,
   m'x = M* and the bounds: with the force fixed, less friction torque is more motor torque;
   the quadratic term makes the split among the friction brakes unique (as even as the bounds
   and the yaw moment allow) and leaves the motor alone.

Each QP is solved through ``qpsolvers`` (any installed backend; sets the solver up every call)
or a backend's persistent API (OSQP: ``setup`` once, ``update`` the vectors, warm start;
Clarabel: ``update`` q and b) for the closed loop.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from models.layout import WHEEL_TORQUES, Input

N = Input.size()
FRICTION = np.array([1.0, 1.0, 1.0, 1.0, 0.0])
BIG = 1e30  # "no bound": OSQP's generated code rejects infinite bounds


@dataclass(frozen=True)
class Demand:
    """One sample's allocation problem, all in kN and kN m."""

    F: float  # braking force demand [kN], >= 0
    M_z: float  # yaw moment demand [kN m], > 0 to the left
    motor_limit: float  # [kN m]
    wheel_capacity: np.ndarray  # [4] braking torque each wheel can carry [kN m]


@dataclass(frozen=True)
class Allocation:
    """An allocation: the torques ``x`` [kN m] and the braking force [kN] and yaw moment [kN m] they
    deliver."""

    x: np.ndarray  # [kN m]
    F: float  # delivered [kN]
    M_z: float  # delivered [kN m]


def demand_rows(R: float, l: float) -> np.ndarray:
    """Rows of [a'; m']: braking force [kN] and yaw moment [kN m] per kN m of torque."""
    return np.vstack([np.ones(N) / R, (l / R) * np.array([-1.0, 1.0, -1.0, 1.0, 0.0])])


def _constraints(D: np.ndarray, demand: Demand, fixed: np.ndarray | None):
    """OSQP form: rows [I; wheels; (D if fixed)] x in [lower, upper]."""
    upper_x = np.array([BIG, BIG, BIG, BIG, max(demand.motor_limit, 0.0)])
    cap = np.maximum(demand.wheel_capacity, 0.0)
    rows = [np.eye(N), WHEEL_TORQUES]
    lower = [np.zeros(N), np.full(4, -BIG)]
    upper = [upper_x, cap]
    if fixed is not None:
        rows.append(D)
        lower.append(fixed)
        upper.append(fixed)
    return np.vstack(rows), np.concatenate(lower), np.concatenate(upper)


@dataclass(frozen=True)
class QP:
    """min 1/2 x'Px + q'x s.t. lower <= A x <= upper."""

    P: np.ndarray
    q: np.ndarray
    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


class Allocator:
    """The two-step allocation for fixed weights and geometry, with a chosen QP backend."""

    def __init__(
        self,
        R: float,
        l: float,
        w_F: float,
        w_M: float,
        solver: str,
        api: str,
        eps_tracking: float = 1e-6,
        eps_split: float = 1.0,
    ) -> None:
        self.D = demand_rows(R, l)
        self.W = np.diag([w_F, w_M])
        self.eps_tracking = eps_tracking
        self.eps_split = eps_split
        self.solver = solver
        self.api = api
        self._persistent: dict[str, PersistentOSQP | PersistentClarabel] = {}

    def reset(self) -> None:
        """Drop the persistent solvers (and their warm starts): the next allocation starts as
        a new allocator's would."""
        self._persistent.clear()

    def tracking_qp(self, demand: Demand) -> QP:
        """Step 1: the torques that track the demanded braking force and yaw moment best (weighted
        least squares)."""
        d = np.array([demand.F, demand.M_z])
        P = 2.0 * (self.D.T @ self.W @ self.D + self.eps_tracking * np.eye(N))
        q = -2.0 * self.D.T @ self.W @ d
        return QP(P, q, *_constraints(self.D, demand, None))

    def regen_qp(self, demand: Demand, achieved: np.ndarray) -> QP:
        """Step 2: among the torques that deliver what step 1 ``achieved``, those with the least
        friction braking (the most regeneration)."""
        P = 2.0 * self.eps_split * np.diag(FRICTION)
        return QP(P, FRICTION.copy(), *_constraints(self.D, demand, achieved))

    def _solve(self, name: str, qp: QP) -> np.ndarray | None:
        if self.api == "qpsolvers":
            return solve_with_qpsolvers(qp, self.solver)
        if name not in self._persistent:
            backend = PersistentOSQP if self.solver == "osqp" else PersistentClarabel
            self._persistent[name] = backend(qp)
        return self._persistent[name].solve(qp)

    def allocate(self, demand: Demand) -> Allocation | None:
        """The allocation, or None if a QP failed (the caller falls back)."""
        x = self._solve("tracking", self.tracking_qp(demand))
        if x is None:
            return None
        achieved = self.D @ x
        x2 = self._solve("regen", self.regen_qp(demand, achieved))
        x = x2 if x2 is not None else x
        F, M_z = self.D @ x
        return Allocation(np.clip(x, 0.0, None), float(F), float(M_z))


def solve_with_qpsolvers(qp: QP, solver: str) -> np.ndarray | None:
    """Solve through qpsolvers with any installed backend; None if it fails."""
    import qpsolvers

    lb, ub = qp.lower[:N], qp.upper[:N]
    rest_A, rest_l, rest_u = qp.A[N:], qp.lower[N:], qp.upper[N:]
    equal = rest_l == rest_u
    G = np.vstack([rest_A[~equal], -rest_A[~equal]])
    h = np.concatenate([rest_u[~equal], -rest_l[~equal]])
    keep = np.abs(h) < BIG / 2
    with warnings.catch_warnings():  # a failed solve is the caller's fallback, counted there
        warnings.simplefilter("ignore", UserWarning)
        x = qpsolvers.solve_qp(
            sp.csc_matrix(qp.P), qp.q, G=sp.csc_matrix(G[keep]), h=h[keep],
            A=sp.csc_matrix(rest_A[equal]) if equal.any() else None,
            b=rest_u[equal] if equal.any() else None,
            lb=lb, ub=np.minimum(ub, BIG), solver=solver,
        )  # fmt: skip
    return None if x is None else np.asarray(x, dtype=float)


class PersistentOSQP:
    """OSQP set up once; each sample updates q and the bounds and warm starts."""

    def __init__(self, qp: QP) -> None:
        import osqp

        self.solver = osqp.OSQP()
        # OSQP keeps pointers to P and A at setup rather than copies: hand it its own copies
        self.solver.setup(
            sp.csc_matrix(np.triu(qp.P)).copy(), qp.q.copy(), sp.csc_matrix(qp.A).copy(),
            qp.lower.copy(), qp.upper.copy(), verbose=False, eps_abs=1e-9, eps_rel=1e-9,
            polishing=True, warm_starting=True, max_iter=20000,
        )  # fmt: skip

    def solve(self, qp: QP) -> np.ndarray | None:
        """The solution, warm started from the previous one; None unless OSQP solved it."""
        self.solver.update(q=qp.q, l=qp.lower, u=qp.upper)
        result = self.solver.solve(raise_error=False)
        if result.info.status_val not in (1, 2):  # solved / solved inaccurate
            return None
        return np.asarray(result.x, dtype=float)


class PersistentClarabel:
    """Clarabel set up once; each sample updates q and b."""

    def __init__(self, qp: QP) -> None:
        import clarabel

        self.equal = qp.lower == qp.upper
        self.finite = ~self.equal & (qp.upper < BIG / 2)
        self.finite_low = ~self.equal & (qp.lower > -BIG / 2)
        A, b = self._cone_form(qp)
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        cones = [clarabel.ZeroConeT(int(self.equal.sum()))] if self.equal.any() else []
        cones.append(clarabel.NonnegativeConeT(int(self.finite.sum() + self.finite_low.sum())))
        self.solver = clarabel.DefaultSolver(
            sp.csc_matrix(np.triu(qp.P)), qp.q, A, b, cones, settings
        )

    def _cone_form(self, qp: QP) -> tuple[sp.csc_matrix, np.ndarray]:
        """Equalities (zero cone) first, then A x <= u and -A x <= -l (nonnegative cone)."""
        A = np.vstack([qp.A[self.equal], qp.A[self.finite], -qp.A[self.finite_low]])
        b = np.concatenate(
            [qp.upper[self.equal], qp.upper[self.finite], -qp.lower[self.finite_low]]
        )
        return sp.csc_matrix(A), b

    def solve(self, qp: QP) -> np.ndarray | None:
        """The solution; None unless Clarabel solved it."""
        _, b = self._cone_form(qp)
        self.solver.update(q=qp.q, b=b)
        result = self.solver.solve()
        if str(result.status) not in ("Solved", "AlmostSolved"):
            return None
        return np.asarray(result.x, dtype=float)
