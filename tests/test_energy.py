"""Power balance of the 8-DOF plant at arbitrary states, cornering included.

With T = m/2 [(u_f - h' r phi)^2 + (v + h' dphi)^2] + I_x/2 dphi^2 + I_z/2 r^2 + J r dphi
+ (I_y - I_z)/2 r^2 phi^2 + I_w/2 sum omega^2 and V = (c_phi1 + c_phi2 - m g h')/2 phi^2,
eqs (1)-(8) give d(T + V)/dt = tyre-force power on the body + wheel-torque power - roll damping,
up to one term: the Lagrangian yaw equation has (m h'^2 + I_y - I_z)(phi^2 dr + 2 r phi dphi)
that the paper's small-roll eq (3) drops. The test closes the balance with exactly that term's
power, so any other error in the mass matrix or the forces shows.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from models.layout import State


def power_balance(p, x, u, delta, dx, Fx, Fy):
    uf, v, r, phi, dphi = x[:5]
    du, dv, dr, _, ddphi = dx[:5]
    omega, domega = x[5:9], dx[5:9]
    m, h, J = p.m, p.h_roll, p.I_z * p.theta_r - p.I_xz
    A, B = uf - h * r * phi, v + h * dphi
    dA, dB = du - h * dr * phi - h * r * dphi, dv + h * ddphi
    dT = (
        m * (A * dA + B * dB)
        + p.I_x * dphi * ddphi
        + p.I_z * r * dr
        + J * (dr * dphi + r * ddphi)
        + (p.I_y - p.I_z) * (r * dr * phi**2 + r**2 * phi * dphi)
        + p.I_w * np.dot(omega, domega)
    )
    dV = (p.c_phi1 + p.c_phi2 - m * p.g * h) * phi * dphi
    front = np.array([1, 1, 0, 0], dtype=bool)
    F_X = np.where(front, Fx * np.cos(delta) - Fy * np.sin(delta), Fx)
    F_Y = np.where(front, Fx * np.sin(delta) + Fy * np.cos(delta), Fy)
    x_pos = np.array([p.a, p.a, -p.b, -p.b])
    y_pos = np.array([-p.l, p.l, -p.l, p.l])
    tyres_on_body = np.sum(F_X * (uf - y_pos * r) + F_Y * (v + x_pos * r))
    M_br = np.array([u[0] + u[4] / 2, u[1] + u[4] / 2, u[2], u[3]])
    wheels = -np.dot(M_br * np.tanh(omega / p.omega_eps) + p.R * Fx, omega)
    damping = (p.k_phi1 + p.k_phi2) * dphi**2
    return dT + dV - (tyres_on_body + wheels - damping)


def dropped_yaw_term(p, x, dx):
    """The yaw moment a Lagrangian derivation adds to eq (3) and the paper drops (O(phi^2))."""
    r, phi, dphi, dr = x[2], x[3], x[4], dx[2]
    return (p.m * p.h_roll**2 + p.I_y - p.I_z) * (phi**2 * dr + 2 * r * phi * dphi)


@given(
    speed=st.floats(5.0, 40.0),
    v=st.floats(-1.0, 1.0),
    r=st.floats(-0.4, 0.4),
    phi=st.floats(-0.05, 0.05),
    dphi=st.floats(-0.3, 0.3),
    slips=st.lists(st.floats(-0.1, 0.05), min_size=4, max_size=4),
    torques=st.lists(st.floats(0.0, 600.0), min_size=5, max_size=5),
    delta=st.floats(-0.05, 0.05),
    rolling=st.booleans(),
)
@settings(max_examples=150, deadline=None)
def test_power_balance(plant, params, speed, v, r, phi, dphi, slips, torques, delta, rolling):
    p = params.vehicle
    if not rolling:
        phi = dphi = 0.0
    x = State.vector(u_f=speed, v=v, r=r, phi=phi, dphi=dphi)
    x[State.omega_1r : State.omega_2l + 1] = speed * (1 + np.array(slips)) / p.R
    u = np.array(torques)
    dx = np.asarray(plant.dynamics(x, u, delta, 0.5)).ravel()
    Fx, Fy = (np.asarray(s).ravel() for s in plant.signals(x, u, delta, 0.5)[:2])
    residual = power_balance(p, x, u, delta, dx, Fx, Fy)
    # the balance closes to rounding once the power of the dropped yaw term is counted
    expected = x[State.r] * dropped_yaw_term(p, x, dx)
    assert abs(residual - expected) < 1e-11 * p.m * p.g * speed
    if not rolling:
        assert expected == 0.0
