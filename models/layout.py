"""Named layouts of the model's vectors, and the sign conventions every module follows.

Sign conventions (the paper's, made explicit; docs/modelling.md), stated here once:

- Vehicle axes: x forward, y left, z up. Yaw rate ``r`` > 0 turns left; steer ``delta`` > 0 left.
- Right wheels at y = -l, left wheels at y = +l. Wheel suffixes: ``1r, 1l`` front, ``2r, 2l`` rear.
- Slip angles (eqs 19-20) ``alpha_1 = delta - (v + a r)/u_f``, ``alpha_2 = -(v - b r)/u_f``; a
  positive slip angle gives a positive (leftward) lateral force.
- Longitudinal slip ``kappa_i = (R omega_i - u_wi)/u_wi``; braking gives ``kappa < 0``, ``F_x < 0``.
- Braking torques are magnitudes >= 0 opposing the wheel's rotation; the motor torque ``M_rb`` is
  split equally over the two front wheels (eqs 9-12).
- Roll ``phi`` > 0 leans the body to the left; in a steady left turn ``phi`` < 0 and the right
  (outer) wheels gain load.
- Global path: ``x, y`` of the CG in the road frame, heading ``psi`` (counter-clockwise).
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import IntEnum
from typing import Any

import numpy as np


class Layout(IntEnum):
    """An IntEnum whose members name the entries of a vector, in order."""

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The entries' names, in vector order."""
        return tuple(member.name for member in cls)

    @classmethod
    def size(cls) -> int:
        """The vector's length."""
        return len(cls)

    @classmethod
    def vector(cls, **values: float) -> np.ndarray:
        """A numpy vector from named entries; entries not given are 0. Unknown names raise."""
        unknown = set(values) - set(cls.names())
        if unknown:
            raise KeyError(f"{cls.__name__} has no entries {sorted(unknown)}; it has {cls.names()}")
        out = np.zeros(len(cls))
        for name, value in values.items():
            out[cls[name]] = value
        return out


def runtime_layout(name: str, names: Sequence[str]) -> Any:
    """A :class:`Layout` whose entries are known only at run time (e.g. the plant state
    followed by further signals). Typed Any: a type checker cannot see members made at run
    time, and would reject every ``Sim.u_f``."""
    factory: Any = Layout
    return factory(name, list(names), start=0)


class State(Layout):
    """Full plant state: 8 DOF (9 first-order states) plus the path."""

    u_f = 0  # forward speed [m/s]
    v = 1  # lateral speed [m/s]
    r = 2  # yaw rate [rad/s]
    phi = 3  # roll angle [rad]
    dphi = 4  # roll rate [rad/s]
    omega_1r = 5  # wheel speeds [rad/s]
    omega_1l = 6
    omega_2r = 7
    omega_2l = 8
    x = 9  # CG position in the road frame [m]
    y = 10
    psi = 11  # heading [rad]


class Reduced(Layout):
    """The controllers' reduced state z (quasi-static wheels, Appendix 1)."""

    u_f = 0
    v = 1
    r = 2
    phi = 3
    dphi = 4


class Input(Layout):
    """The five braking torques [N m], all >= 0."""

    M_fr1r = 0  # friction brake, front right
    M_fr1l = 1  # friction brake, front left
    M_fr2r = 2  # friction brake, rear right
    M_fr2l = 3  # friction brake, rear left
    M_rb = 4  # regenerative torque of the motor at the front axle (wheel side, both wheels)


class Wheel(Layout):
    """Wheel order of every per-wheel vector (forces, loads, slips)."""

    w1r = 0
    w1l = 1
    w2r = 2
    w2l = 3


WHEEL_SPEEDS = slice(State.omega_1r, State.omega_2l + 1)
BODY = slice(State.u_f, State.dphi + 1)
WHEEL_LABELS = ("1r", "1l", "2r", "2l")
# Geometry of each wheel in Wheel order: +1 front / -1 rear, and the side sign (y = side * l).
IS_FRONT = np.array([1.0, 1.0, 0.0, 0.0])
# Eqs (9)-(12): total braking torque per wheel (Wheel order) = WHEEL_TORQUES @ u (Input order);
# each front wheel carries its friction torque and half the motor's.
WHEEL_TORQUES = np.array(
    [
        [1.0, 0.0, 0.0, 0.0, 0.5],
        [0.0, 1.0, 0.0, 0.0, 0.5],
        [0.0, 0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 1.0, 0.0],
    ]
)
SIDE = np.array([-1.0, 1.0, -1.0, 1.0])
