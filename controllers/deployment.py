"""What a controller hands to C code generation: its step as one CasADi Function, documented.

A :class:`Deployment` names the step's arguments and results with their sizes, units and
meaning (the generated header is written from them), says which results feed which arguments
at the next sample (the controller's memory), and the tolerance to which the generated C must
reproduce the Python controller.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from models.layout import Input, Reduced
from models.units import BASE_UNITS, SIGNAL_UNITS


@dataclass(frozen=True)
class Port:
    """One argument or result of the step: its name in the Function, unit and meaning.

    ``unit``: one unit for every element, or one per element separated by ", " (e.g.
    "m/s, m/s, rad/s, rad, rad/s" for z); "-" is dimensionless, "SI" each element in the SI
    unit of the signal it names (:data:`models.units.SIGNAL_UNITS`). ``names``: the elements'
    names, where the port is a vector of named signals (what an FMU calls its variables)."""

    name: str
    unit: str
    doc: str
    names: tuple[str, ...] = ()

    def element_units(self, size: int) -> list[str]:
        """Each element's unit ("" where the port does not state one an FMU could carry)."""
        parts = self.unit.split(", ")
        if len(parts) == size:
            return parts
        if self.unit == "SI" and len(self.names) == size:
            return [SIGNAL_UNITS.get(name, "") for name in self.names]
        return [self.unit if self.unit in BASE_UNITS else ""] * size


@dataclass(frozen=True)
class Deployment:
    """A controller's step for code generation.

    ``memory`` maps a result to the argument it becomes at the next sample (e.g. P -> P_prev);
    ``tolerance`` is the relative agreement required of the C results (floored at
    ``tolerance`` times each result's largest magnitude over the trace); ``libraries``: the
    libraries of the installed casadi the C links (none: C99 and libm only); ``judged``: the
    QP solvers inside the step whose failure the step judges itself (its results say so), so
    their flag must not end the step (CasADi's generated caller returns on it, while its
    Python evaluation goes on); ``limits``: a DAQP solver's iteration limit by name (the
    generated C takes DAQP's defaults, :mod:`models.generated_c`); ``initial``: a Function of
    the step's arguments giving its results before any step (an FMU's outputs after
    initialisation: the plant's state and its signals there), None where they are 0;
    ``period_s``: how often the step runs where that is not the controller's sample (the
    brake ECU's cycle).
    """

    name: str  # C identifier prefix: regen_<name>_step
    function: ca.Function
    inputs: tuple[Port, ...]
    outputs: tuple[Port, ...]
    summary: str
    tolerance: float
    memory: dict[str, str] = field(default_factory=dict)
    libraries: tuple[str, ...] = ()
    judged: tuple[str, ...] = ()
    limits: dict[str, int] = field(default_factory=dict)
    initial: ca.Function | None = None
    period_s: float | None = None  # the step's own period [s]; None: the controller's sample
    # the agreement required of the single-precision build (casadi_real float) with the double
    # results the trace recorded, every result on its vector's largest magnitude over the trace
    float_tolerance: float = 1e-4
    # results the float build is not judged on, each with why (its errors are still printed):
    # e.g. a QP's multipliers, which are not unique where its active constraints are dependent
    float_unchecked: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        f = self.function
        names_in = [f.name_in(i) for i in range(f.n_in())]
        names_out = [f.name_out(i) for i in range(f.n_out())]
        if [p.name for p in self.inputs] != names_in or [p.name for p in self.outputs] != names_out:
            raise ValueError(f"ports of {self.name} do not match {f.name()}'s arguments")
        if not set(self.float_unchecked) <= set(names_out):
            raise ValueError(f"float_unchecked of {self.name} names no result of {f.name()}")


def torque_port(name: str, doc: str) -> Port:
    """A port holding the five torques [N m] in :class:`models.layout.Input` order."""
    return Port(name, "N m", f"{doc} ({', '.join(Input.names())})", Input.names())


# arguments the controllers' steps share, documented once
COMMON_PORTS = {
    port.name: port
    for port in (
        Port(
            "z",
            "m/s, m/s, rad/s, rad, rad/s",
            "reduced state u_f, v, r, phi, dphi",
            Reduced.names(),
        ),
        Port("delta", "rad", "front wheel steer angle"),
        Port("mu", "-", "road friction coefficient the car believes (true, estimated or assumed)"),
        Port("decel", "m/s^2", "driver's deceleration demand (> 0 brakes)"),
        Port("r_des", "rad/s", "reference yaw rate"),
        Port("beta_des", "rad", "reference side slip"),
        Port("charge_limit", "W", "battery charge-power limit"),
    )
}


# the reference and context a step takes after its state and memory, in this order
REFERENCE = ("delta", "mu", "decel", "r_des", "beta_des", "charge_limit")


class Deployable(ABC):
    """A step that can be generated to C: it hands over the step as one documented CasADi
    Function (:meth:`deployment`) and, after each step it made through that Function, the
    call's arguments and results in ``last_call`` (None after a step made otherwise), which
    the recorded trace the C is verified on is made of. The controllers that generate C, the
    state estimator and (through :mod:`workbench.deploy.targets`) the plant share it."""

    last_call: tuple[list, list] | None = None

    @abstractmethod
    def deployment(self) -> Deployment:
        """The step for code generation; ValueError if this configuration cannot be
        generated."""


def ports(*items: str | Port) -> tuple[Port, ...]:
    """Ports in order: a name is one of :data:`COMMON_PORTS`, a Port stands for itself."""
    return tuple(COMMON_PORTS[item] if isinstance(item, str) else item for item in items)


def flat(values: list) -> np.ndarray:
    """Arguments or results of a Function call as one vector (each column-major)."""
    return np.concatenate([np.asarray(v, dtype=float).ravel(order="F") for v in values])
