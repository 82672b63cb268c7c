"""What every form of the real-time iteration's QP gives the controller: one signature,
``build(ocp, tuning) -> QPForm``, in one module per form (:mod:`controllers.nmpc.qp_whole`,
:mod:`controllers.nmpc.qp_lifted`, :mod:`controllers.nmpc.qp_condensed`), each with the
CasADi conic that solves it."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from controllers.nmpc.qp_ldp import ldp_solver
from controllers.nmpc.step import RtiQP


class QPForm(NamedTuple):
    """One QP form of the real-time iteration.

    ``data``: the QP's data as a Function of the plan (and parameters, bounds); ``of``: the QP
    at (plan, par, lbx, ubx) as MX expressions, for the one-Function step; ``at``: the same as
    numbers, for the Python SQP; ``sparsity``: H's and A's, for the conics; ``plugin`` and
    ``options(limit)``: the conic and its options with an iteration limit (None: the
    solver's own); ``restart``: a fallback holds the previous command and restarts cold
    (:func:`controllers.nmpc.step.fallback_rule`); ``project``: (plan, par) -> the plan after
    a step with what the form eliminated re-evaluated exactly (None: the step's plan as it is);
    ``cold_retry``: a warm-started QP whose result fails the KKT test is solved again from no
    initial multipliers in the same sample (:func:`controllers.nmpc.step.cold_retry`);
    ``ldp_order``: DAQP solves the QP's least-distance problem, its transformation computed by
    the step over the rows' nonzeros with the variables in this order
    (:mod:`controllers.nmpc.qp_ldp`; None: the conic takes the QP as it is)."""

    name: str
    plugin: str
    data: ca.Function
    sparsity: dict[str, ca.Sparsity]
    of: Callable[..., RtiQP]
    at: Callable[..., RtiQP]
    options: Callable[[int | None], dict[str, Any]]
    restart: bool = False
    project: ca.Function | None = None
    cold_retry: bool = False
    ldp_order: tuple[int, ...] | None = None

    def conic(self, name: str, limit: int | None) -> ca.Function:
        """The form's QP solver ``name`` with the iteration ``limit``; a failure is a flag,
        not an exception (the step judges the result itself)."""
        opts = {"error_on_fail": False} | self.options(limit)
        if self.ldp_order is not None:
            h, a = self.sparsity["h"], self.sparsity["a"]
            return ldp_solver(name, h, a, np.asarray(self.ldp_order), opts)
        return ca.conic(name, self.plugin, self.sparsity, opts)

    def solver_names(self, name: str) -> tuple[str, ...]:
        """The Functions of the conic ``name`` whose generated C calls a QP solver: itself
        and, solving the least-distance problem, the DAQP conic inside it (last)."""
        return (name, f"{name}_ldp") if self.ldp_order is not None else (name,)
