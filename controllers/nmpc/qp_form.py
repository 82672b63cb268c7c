"""What every form of the real-time iteration's QP gives the controller: one signature,
``build(ocp, tuning) -> QPForm``, in one module per form (:mod:`controllers.nmpc.qp_whole`,
:mod:`controllers.nmpc.qp_lifted`, :mod:`controllers.nmpc.qp_condensed`), each with the
CasADi conic that solves it."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import casadi as ca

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
    initial multipliers in the same sample (:func:`controllers.nmpc.step.cold_retry`)."""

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

    def conic(self, name: str, limit: int | None) -> ca.Function:
        """The form's QP solver ``name`` with the iteration ``limit``; a failure is a flag,
        not an exception (the step judges the result itself)."""
        opts = {"error_on_fail": False} | self.options(limit)
        return ca.conic(name, self.plugin, self.sparsity, opts)
