"""The clairvoyant energy bound: the most any controller could recover on a run's braking phase.

For one run, a single optimal-control problem over the whole braking phase with perfect
knowledge of what comes (ipopt, on the shared reduced model the NMPC uses: multiple shooting,
slips as variables with the quasi-static wheel equations, slips within the peak slip so every
tyre stays inside its friction envelope, 0 <= torques, friction torques <= 3 kN m, the motor's
map and the battery's charge-power limit) maximises the electrical energy into the battery
subject to

- the run's own speed profile (its u_f at every interval's end, to 1 mm/s): the same
  deceleration delivered, so the energy braking makes available is the same;
- the run's deviation budget: the distance to the nominal path (the run's own reference, whose
  course and position are known in advance) within the largest the run reached.

The run's own torques are a feasible point (up to the reduced model's differences from the
plant: no actuator lag, motor speed u_f / R instead of the slipping wheels'), so no controller
can beat the bound by more than those differences; the recovered share is ``energy_pct_of_bound``.
The intervals are ``dt`` = 0.05 s (the NMPC's), the power integrated as piecewise constant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import pandas as pd

from models.build import CarModel
from models.layout import WHEEL_LABELS, Input, Reduced
from models.limits import KN, motor_torque_limit
from models.ocp import stage_functions

DT = 0.05
SPEED_TOLERANCE = 1e-3  # m/s: the run's speed profile, held to this


@dataclass(frozen=True)
class Bound:
    """The clairvoyant energy bound of one run and how ipopt reached it."""

    energy_J: float  # the most electrical energy into the battery over the braking phase
    status: str  # ipopt's return status
    intervals: int
    deviation_budget_m: float


def _samples(trace: pd.DataFrame, times: np.ndarray, column: str) -> np.ndarray:
    return np.interp(times, trace["t"].to_numpy(), trace[column].to_numpy())


def energy_bound(
    car: CarModel, trace: pd.DataFrame, braking_start: float, mu: float, deviation_budget: float
) -> Bound:
    """The bound for the run whose time series is ``trace`` (the simulator's, with its
    ``deviation``), braking from ``braking_start`` on road friction ``mu``. Its model takes one
    friction: a run whose wheels met other frictions (a road of patches) raises ValueError."""
    _check_one_friction(trace, mu)
    p = car.params.vehicle
    end = float(trace["t"].iloc[-1])
    N = int(np.floor((end - braking_start) / DT + 1e-9))
    if N < 2:
        return Bound(0.0, "no braking phase", 0, deviation_budget)
    times = braking_start + DT * np.arange(N + 1)
    at = {c: _samples(trace, times, c) for c in (*Reduced.names(), "x", "y", "psi", "delta",
          "x_ref", "y_ref", "psi_ref", "beta_ref", "P_charge_max")}  # fmt: skip
    course = at["psi_ref"] + at["beta_ref"]
    step, point = stage_functions(car, DT)
    nz, nu, nk = Reduced.size(), Input.size(), 4
    per = nu + nk + nz + 3
    w = ca.MX.sym("w", N * per)
    # the first stage's state is the trace's (DM), every later one a decision (MX)
    z_k: Any = ca.DM([at[name][0] for name in Reduced.names()])
    pos_k: Any = ca.DM([at["x"][0], at["y"][0], at["psi"][0]])
    J: Any = 0.0
    energy: Any = 0.0
    g: list[Any] = []
    lbg: list[float] = []
    ubg: list[float] = []
    peak = float(car.vehicle.tyre.peak_slips(mu)[0])
    lbw, ubw, w0 = [], [], []
    torques = trace[[f"{n}_cmd" for n in Input.names()]].ffill().fillna(0.0)
    for k in range(N):
        base = k * per
        u_k = w[base : base + nu]
        kappa_k = w[base + nu : base + nu + nk]
        z_next = w[base + nu + nk : base + nu + nk + nz]
        pos_next = w[base + nu + nk + nz : base + per]
        qs, _, power = point(z_k, u_k, kappa_k, at["delta"][k], mu)
        J -= DT * power / 1e4
        energy += DT * power
        if k > 0:  # a whisper of input-rate cost keeps the optimum unique
            J += 1e-6 * ca.sumsqr(u_k - w[base - per : base - per + nu])
        map_limit = car.powertrain.regen_limit(z_k[Reduced.u_f] / p.R)
        limit = motor_torque_limit(z_k[Reduced.u_f] / p.R, map_limit, at["P_charge_max"][k])
        lateral = _lateral(pos_next, at["x_ref"][k + 1], at["y_ref"][k + 1], course[k + 1])
        g += [qs, z_next - step(z_k, kappa_k, at["delta"][k], mu),
              pos_next - _pose_next(z_k, pos_k, z_next), z_next[Reduced.u_f] - at["u_f"][k + 1],
              lateral, u_k[Input.M_rb] * KN - limit]  # fmt: skip
        lbg += [0.0] * (nk + nz + 3) + [-SPEED_TOLERANCE, -deviation_budget, -ca.inf]
        ubg += [0.0] * (nk + nz + 3) + [SPEED_TOLERANCE, deviation_budget, 0.0]
        lbw += [0.0] * nu + [-peak] * nk + [-ca.inf] * (nz + 3)
        ubw += [p.max_friction_torque / KN] * 4 + [ca.inf] + [peak] * nk + [ca.inf] * (nz + 3)
        w0 += _guess(trace, torques, times[k], at, k + 1)
        z_k, pos_k = z_next, pos_next
    nlp = {"x": w, "f": J, "g": ca.vertcat(*g)}
    status, recovered = _solved(nlp, energy, w0, (lbw, ubw), (lbg, ubg))
    return Bound(recovered, status, N, deviation_budget)


def _check_one_friction(trace: pd.DataFrame, mu: float) -> None:
    """ValueError unless every wheel of the run met the road friction ``mu`` throughout."""
    wheels = trace[[f"mu_{w}" for w in WHEEL_LABELS]].to_numpy()
    if not np.all(wheels == mu):
        raise ValueError(
            f"the clairvoyant bound takes one friction (mu = {mu}); this run's wheels met "
            f"{sorted(set(np.unique(wheels).tolist()))}: a road of patches has no bound"
        )


def _lateral(pos: Any, x_ref: float, y_ref: float, course: float) -> Any:
    """The position's lateral offset [m] from the reference point, normal to its course
    [rad] (left positive)."""
    return -(pos[0] - x_ref) * np.sin(course) + (pos[1] - y_ref) * np.cos(course)


def _guess(
    trace: pd.DataFrame, torques: pd.DataFrame, t: float, at: dict[str, np.ndarray], k: int
) -> list[float]:
    """The initial guess of one stage's decisions from the run itself: its commanded torques
    at ``t`` [kN m, not negative], zero slips, the state and pose of sample ``k``."""
    row = int(np.searchsorted(trace["t"].to_numpy(), t - 1e-9))
    guess_u = np.clip(torques.iloc[min(row, len(torques) - 1)].to_numpy() / KN, 0.0, None)
    guess_z = [at[name][k] for name in Reduced.names()]
    return [*guess_u, *np.zeros(4), *guess_z, at["x"][k], at["y"][k], at["psi"][k]]


def _pose_next(z_k: Any, pos_k: Any, z_next: Any) -> Any:
    """The car's position [m] and heading [rad] one interval DT on, (x, y, psi), from the
    pose ``pos_k`` and the states at both ends (trapezoidal yaw, midpoint velocity)."""
    speed = ca.vertcat(z_k[Reduced.u_f], z_next[Reduced.u_f])
    r, v = z_next[Reduced.r], z_next[Reduced.v]
    heading = pos_k[2] + 0.5 * DT * (z_k[Reduced.r] + r)
    mean_psi = 0.5 * (pos_k[2] + heading)
    u_mean, v_mean = 0.5 * (speed[0] + speed[1]), 0.5 * (z_k[Reduced.v] + v)
    x_next = pos_k[0] + DT * (u_mean * ca.cos(mean_psi) - v_mean * ca.sin(mean_psi))
    y_next = pos_k[1] + DT * (u_mean * ca.sin(mean_psi) + v_mean * ca.cos(mean_psi))
    return ca.vertcat(x_next, y_next, heading)


def _solved(
    nlp: dict[str, Any], energy: Any, w0: list[float], w_bounds: tuple, g_bounds: tuple
) -> tuple[str, float]:
    """ipopt's return status on the bound's NLP from the guess ``w0`` (clipped into its
    bounds) and the energy [J] its solution recovers."""
    options: dict[str, Any] = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                               "expand": True, "ipopt.max_iter": 500,
                               "ipopt.tol": 1e-8}  # fmt: skip
    solver = ca.nlpsol("energy_bound", "ipopt", nlp, options)
    (lbw, ubw), (lbg, ubg) = w_bounds, g_bounds
    x0 = np.clip(np.array(w0, dtype=float), np.array(lbw), np.array(ubw))
    solution = solver(x0=x0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    energy_of = ca.Function("energy", [nlp["x"]], [energy])
    return solver.stats()["return_status"], float(energy_of(solution["x"]))
