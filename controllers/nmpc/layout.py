"""The NMPC's plan: where each decision sits in the vector the solvers see.

The plan is x_0, then per shooting interval k = 0 ... N-1 the torques u_k [kN m], the slips
kappa_k (scaled by :data:`KAPPA_SCALE`), the soft envelopes' slacks s_k and the next state
x_{k+1}; a state is z (scaled by :data:`Z_SCALE`) and, in the lifted form that HPIPM's stage
structure needs, the previous interval's torques as well. With the wheels in the prediction
(``prediction: wheels``) a state is z and the four wheel speeds (scaled by
:data:`OMEGA_SCALE`), the slips are the states' (no slip decisions), and a third slack softens
the wheels' slip envelope. Every solver, the shift, the warm start
and the generated C's ``x_prev`` port use this one layout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Z_SCALE = np.array([10.0, 1.0, 0.1, 0.05, 0.2])  # typical magnitudes of z, for conditioning
KAPPA_SCALE = 0.05
OMEGA_SCALE = 10.0  # [rad/s]: a wheel speed's change over a plan, about 4 % slip at 80 rad/s


@dataclass(frozen=True)
class PlanLayout:
    """Offsets of the plan of ``horizon`` intervals; ``lifted``: each state carries the previous
    torques (the input-rate term stage-wise, for HPIPM); ``wheels``: the state carries the wheel
    speeds, the slips are not decisions."""

    horizon: int
    lifted: bool = False
    wheels: bool = False
    nu: int = 5  # the four friction torques and the motor's

    @property
    def nz(self) -> int:
        """The model's state: z = [u_f, v, r, phi, dphi] (and the four wheel speeds)."""
        return 9 if self.wheels else 5

    @property
    def nk(self) -> int:
        """The wheels' slips as decisions (the quasi-static wheels' only)."""
        return 0 if self.wheels else 4

    @property
    def ns(self) -> int:
        """The soft envelopes' slacks: yaw rate, side slip (and the wheels' slip)."""
        return 3 if self.wheels else 2

    @property
    def z_scale(self) -> np.ndarray:
        """The typical magnitudes the model's state is scaled by."""
        return np.r_[Z_SCALE, np.full(4, OMEGA_SCALE)] if self.wheels else Z_SCALE

    @property
    def nx(self) -> int:
        """One state block: z (and, lifted, the previous torques)."""
        return self.nz + self.nu if self.lifted else self.nz

    @property
    def per(self) -> int:
        """One interval's block: u_k, kappa_k, s_k, x_{k+1}."""
        return self.nu + self.nk + self.ns + self.nx

    @property
    def size(self) -> int:
        """The whole plan's length."""
        return self.nx + self.horizon * self.per

    def start(self, k: int) -> int:
        """Where interval ``k``'s block starts."""
        return self.nx + k * self.per

    def u(self, k: int) -> slice:
        """Interval ``k``'s torques [kN m]."""
        return slice(self.start(k), self.start(k) + self.nu)

    def kappa(self, k: int) -> slice:
        """Interval ``k``'s slips (scaled)."""
        begin = self.start(k) + self.nu
        return slice(begin, begin + self.nk)

    def slack(self, k: int) -> slice:
        """Interval ``k``'s envelope slacks."""
        begin = self.start(k) + self.nu + self.nk
        return slice(begin, begin + self.ns)

    def z(self, k: int) -> slice:
        """The state z at the start of interval ``k`` (scaled): x_0's, else interval k-1's
        next state."""
        return self.z_next(k - 1) if k else slice(0, self.nz)

    def z_next(self, k: int) -> slice:
        """The state z at the end of interval ``k`` (scaled)."""
        begin = self.start(k) + self.nu + self.nk + self.ns
        return slice(begin, begin + self.nz)

    def lifted_u(self, k: int) -> slice:
        """The lifted previous torques at the end of interval ``k`` (lifted layout only)."""
        return slice(self.start(k) + self.per - self.nu, self.start(k) + self.per)
