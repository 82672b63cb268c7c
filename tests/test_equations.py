"""The plant's derivatives satisfy the paper's equations (1)-(17) as docs/modelling.md writes them.

An independent numpy transcription of the printed equations, evaluated with the plant's own
tyre forces: the symbolic mass-matrix solve and the closed-form load transfer must satisfy
them to rounding at arbitrary states.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from models.build import build_model
from models.layout import Input, State
from models.parameters import load_params


def residuals(p, x, u, delta, dx, Fx, Fy, Fz):
    u_f, v, r, phi, dphi = x[:5]
    du, dv, dr, _, ddphi = dx[:5]
    front = np.array([1, 1, 0, 0], dtype=bool)
    F_X = np.where(front, Fx * np.cos(delta) - Fy * np.sin(delta), Fx)
    F_Y = np.where(front, Fx * np.sin(delta) + Fy * np.cos(delta), Fy)
    h1, m = p.h_roll, p.m
    J = p.I_z * p.theta_r - p.I_xz
    M_Z = p.a * (F_Y[0] + F_Y[1]) - p.b * (F_Y[2] + F_Y[3])
    M_Z += p.l * (F_X[0] - F_X[1] + F_X[2] - F_X[3])
    eq1 = m * (du - r * v - h1 * phi * dr - 2 * h1 * r * dphi) - F_X.sum()
    eq2 = m * (dv + r * u_f + h1 * ddphi - h1 * r**2 * phi) - F_Y.sum()
    eq3 = p.I_z * dr + J * ddphi - m * h1 * (du - r * v) * phi - M_Z
    eq4 = (
        (p.I_x + m * h1**2) * ddphi
        + m * h1 * (dv + r * u_f)
        + J * dr
        - (m * h1**2 + p.I_y - p.I_z) * r**2 * phi
        + (p.k_phi1 + p.k_phi2) * dphi
        + (p.c_phi1 + p.c_phi2 - m * p.g * h1) * phi
    )
    M_br = np.array([u[0] + u[4] / 2, u[1] + u[4] / 2, u[2], u[3]])
    omega = x[5:9]
    wheels = p.I_w * dx[5:9] + M_br * np.tanh(omega / p.omega_eps) + p.R * Fx
    static = 0.5 * m * p.g * np.array([p.b, p.b, p.a, p.a]) / p.L
    dF = np.array(
        [
            (-p.c_phi1 * phi - p.k_phi1 * dphi + (F_Y[0] + F_Y[1]) * p.h_rc) / (2 * p.l),
            (-p.c_phi2 * phi - p.k_phi2 * dphi + (F_Y[2] + F_Y[3]) * p.h_rc) / (2 * p.l),
        ]
    )
    loads = Fz - (static + np.array([dF[0], -dF[0], dF[1], -dF[1]]))
    return np.array([eq1, eq2, eq3, eq4]), wheels, loads


@pytest.fixture(scope="module")
def long_transfer_car(tmp_path_factory):
    path = tmp_path_factory.mktemp("p") / "long.yaml"
    path.write_text("vehicle:\n  longitudinal_load_transfer: true\n")
    return build_model(load_params(path))


STATES = st.fixed_dictionaries(
    {
        "u_f": st.floats(5.0, 40.0),
        "beta": st.floats(-0.05, 0.05),
        "r": st.floats(-0.3, 0.3),
        "phi": st.floats(-0.05, 0.05),
        "dphi": st.floats(-0.2, 0.2),
        "slips": st.lists(st.floats(-0.2, 0.05), min_size=4, max_size=4),
        "torques": st.lists(st.floats(0.0, 800.0), min_size=5, max_size=5),
        "delta": st.floats(-0.05, 0.05),
        "mu": st.floats(0.1, 0.9),
    }
)


def _state(s, R):
    x = State.vector(u_f=s["u_f"], v=s["beta"] * s["u_f"], r=s["r"], phi=s["phi"], dphi=s["dphi"])
    x[State.omega_1r : State.omega_2l + 1] = s["u_f"] * (1 + np.array(s["slips"])) / R
    return x


@given(s=STATES)
@settings(max_examples=150, deadline=None)
def test_plant_satisfies_equations_1_to_17(plant, params, s):
    p = params.vehicle
    x = _state(s, p.R)
    u = np.array(s["torques"])
    dx = np.asarray(plant.dynamics(x, u, s["delta"], s["mu"])).ravel()
    Fx, Fy, Fz = (np.asarray(v).ravel() for v in plant.signals(x, u, s["delta"], s["mu"])[:3])
    chassis, wheels, loads = residuals(p, x, u, s["delta"], dx, Fx, Fy, Fz)
    scale = p.m * p.g
    assert np.abs(chassis).max() < 1e-9 * scale
    assert np.abs(wheels).max() < 1e-9 * scale
    # eqs (13)-(17) hold up to the smooth lower bound on the load, which adds Fz_eps^2 / (4 Fz)
    # per wheel (and as much again at most through the side forces in eq 17)
    if Fz.min() > 500.0:
        assert np.abs(loads).max() < p.Fz_eps**2 / (2 * Fz.min())
    assert np.isclose(dx[State.phi], s["dphi"])


@given(s=STATES)
@settings(max_examples=50, deadline=None)
def test_longitudinal_load_transfer_option(long_transfer_car, plant, s):
    """With the option on, braking moves m h_cg a_x / L of load to the front axle."""
    car = long_transfer_car
    p = car.params.vehicle
    x = _state(s, p.R)
    u = np.array(s["torques"])
    sig_on = car.plant.signals(x, u, s["delta"], s["mu"])
    sig_off = plant.signals(x, u, s["delta"], s["mu"])
    Fz_on, Fz_off = np.asarray(sig_on[2]).ravel(), np.asarray(sig_off[2]).ravel()
    # near wheel lift the smooth bound, not the transfer, sets the loads
    assume(min(Fz_on.min(), Fz_off.min()) >= 500.0)
    Fx, Fy = np.asarray(sig_on[0]).ravel(), np.asarray(sig_on[1]).ravel()
    front = np.array([1, 1, 0, 0], dtype=bool)
    F_X = np.where(front, Fx * np.cos(s["delta"]) - Fy * np.sin(s["delta"]), Fx)
    a_x = F_X.sum() / p.m
    front_gain = Fz_on[:2].sum() - Fz_off[:2].sum()
    expected = -p.m * p.h_cg * a_x / p.L
    assert front_gain == pytest.approx(expected, rel=1e-3, abs=2 * p.Fz_eps)
    assert Fz_on.sum() == pytest.approx(Fz_off.sum(), abs=4 * p.Fz_eps)


def test_longitudinal_transfer_loads_the_front_when_braking(long_transfer_car):
    car = long_transfer_car
    p = car.params.vehicle
    x = _state({**dict(u_f=25.0, beta=0, r=0, phi=0, dphi=0), "slips": [-0.02] * 4}, p.R)
    Fz = np.asarray(car.plant.signals(x, Input.vector(), 0.0, 0.8)[2]).ravel()
    static = 0.5 * p.m * p.g * np.array([p.b, p.b, p.a, p.a]) / p.L
    assert np.all(Fz[:2] > static[:2]) and np.all(Fz[2:] < static[2:])
